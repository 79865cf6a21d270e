"""The documentation against the code: every example of the user guide and the README runs,
and every public name has an entry in the API reference.

A page's ```python and ```bash blocks run in document order in one temporary directory
(a later block may read what an earlier one wrote), the Python blocks in one namespace per
page, the ``predictive-control`` lines of a bash block through the command line's ``main``
in this process, each expected to exit 0. Output and syntax are shown in ```text blocks,
which do not run. The examples keep their runs short (fractions of a second to a few
seconds of simulated time) so that this file stays in the quick tier.
"""

from __future__ import annotations

import importlib
import importlib.util
import re
import shlex
from pathlib import Path

import pytest

import predictive_control
from predictive_control.cli import main as cli_main

ROOT = Path(__file__).resolve().parent.parent
DOCS = ROOT / "docs"
GUIDE_PAGES = sorted((DOCS / "guide").glob("*.md"))
EXAMPLE_PAGES = [ROOT / "README.md", *GUIDE_PAGES]
FENCE = re.compile(r"^```(\w+)[^\n]*\n(.*?)^```\s*$", re.MULTILINE | re.DOTALL)
RUN_LANGUAGES = ("python", "bash")
NEEDS = {"plants.md": ("mujoco",), "sweeps.md": ("distributed",)}
"""Optional packages a page's examples need (the [mujoco] and [sweep] extras)."""
REFERENCE_DIRECTIVE = re.compile(
    r"^\.\. auto(?:class|function|exception|data)::\s+(\S+)", re.MULTILINE
)
SETTINGS_TYPES = (
    "predictive_control.control.settings.RecedingHorizonSettings",
    "predictive_control.experiments.scenario.Scenario",
    "predictive_control.experiments.sweeps.SweepBase",
    "predictive_control.experiments.sweeps.Execution",
    "predictive_control.experiments.sweeps.StabilityCriterion",
)
"""Settings types outside ``predictive_control.__all__`` that the guide uses."""


def code_blocks(page: Path) -> list[tuple[str, str]]:
    """(language, code) of every fenced block of ``page``, in order."""
    return [(m.group(1), m.group(2)) for m in FENCE.finditer(page.read_text(encoding="utf-8"))]


def command_lines(code: str) -> list[str]:
    """The commands of a bash block, ``\\`` continuations joined, comments dropped."""
    joined = re.sub(r"\\\n\s*", " ", code)
    lines = [line.split(" #")[0].strip() for line in joined.splitlines()]
    return [line for line in lines if line and not line.startswith("#")]


def run_page(page: Path, workdir: Path, monkeypatch) -> int:
    """Run every runnable block of ``page`` in ``workdir``; the number of blocks run."""
    monkeypatch.chdir(workdir)
    namespace: dict = {"__name__": "__main__"}
    ran = 0
    for i, (language, code) in enumerate(code_blocks(page)):
        if language not in RUN_LANGUAGES:
            continue
        where = f"{page.name}, block {i + 1}"
        if language == "python":
            exec(compile(code, where, "exec"), namespace)
        else:
            for line in command_lines(code):
                words = shlex.split(line)
                if words[0] != "predictive-control":
                    pytest.fail(f"{where}: {line!r} is not a predictive-control command")
                assert cli_main(words[1:]) == 0, f"{where}: {line!r} did not exit 0"
        ran += 1
    return ran


README_SETUP = ("pip install", "python3 -m venv", "pytest")
"""README lines that install or test (checked by CI itself, not run here)."""


@pytest.mark.parametrize("page", EXAMPLE_PAGES, ids=lambda p: p.name)
def test_every_example_of_the_page_runs(page, tmp_path, monkeypatch, capsys):
    """Each Python block and each predictive-control command of the page runs without an
    error (the commands exit 0), in order, in a fresh directory."""
    for package in NEEDS.get(page.name, ()):
        pytest.importorskip(package, reason=f"{page.name} needs {package}")
    if page.name == "README.md":
        text = page.read_text(encoding="utf-8")
        for block in FENCE.finditer(text):
            if block.group(1) == "bash" and any(s in block.group(2) for s in README_SETUP):
                text = text.replace(block.group(0), "```text\n" + block.group(2) + "```\n")
        page = tmp_path / "README.md"
        page.write_text(text, encoding="utf-8")
        (tmp_path / "run").mkdir()
        assert run_page(page, tmp_path / "run", monkeypatch) >= 2
        return
    assert run_page(page, tmp_path, monkeypatch) >= 1


def test_every_guide_page_has_an_example():
    """No guide page is prose only: each has a block the test above runs."""
    for page in GUIDE_PAGES:
        if page.name == "index.md":
            continue
        languages = [language for language, _ in code_blocks(page)]
        assert any(lang in RUN_LANGUAGES for lang in languages), page.name


def reference_entries() -> set[str]:
    """The objects the API reference documents (``.. autoX:: name``)."""
    entries: set[str] = set()
    for page in (DOCS / "reference").glob("*.rst"):
        entries |= set(REFERENCE_DIRECTIVE.findall(page.read_text(encoding="utf-8")))
    return entries


def test_every_public_name_has_a_reference_entry():
    """Each name of ``predictive_control.__all__`` and each settings type the guide uses
    is documented by an autodoc directive of docs/reference/."""
    entries = reference_entries()
    public = {f"predictive_control.{name}" for name in predictive_control.__all__}
    missing = sorted((public | set(SETTINGS_TYPES)) - entries)
    assert not missing, f"no reference entry for {missing}"


def test_every_reference_entry_names_an_object_that_exists():
    """No reference entry points at a name the package does not have (a rename would
    otherwise leave an empty entry behind)."""
    for entry in sorted(reference_entries()):
        module_name, _, attribute = entry.rpartition(".")
        assert importlib.util.find_spec(module_name) is not None, entry
        module = importlib.import_module(module_name)
        assert hasattr(module, attribute), entry


def test_every_guide_page_is_in_the_table_of_contents():
    """Each guide page is listed in docs/guide/index.md (Sphinx warns on an orphan, but
    only when it builds)."""
    toc = (DOCS / "guide" / "index.md").read_text(encoding="utf-8")
    for page in GUIDE_PAGES:
        if page.name != "index.md":
            assert re.search(rf"^{page.stem}$", toc, re.MULTILINE), page.name
