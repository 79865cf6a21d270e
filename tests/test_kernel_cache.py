"""The kernels' cache directory: named by a digest of the kernel modules' sources, so that a
change to a kernel another one calls compiles the caller afresh too."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

from predictive_control import compiled
from predictive_control.compiled import kernel_cache_dir, kernel_sources_digest


def _package(root: Path) -> Path:
    pkg = root / "pkg"
    (pkg / "sub").mkdir(parents=True)
    (pkg / "__init__.py").write_text("")
    (pkg / "sub" / "__init__.py").write_text("")
    (pkg / "sub" / "kernel.py").write_text(
        "from ..constants import LIMIT\nfrom ..compiled import jit\n\n@jit\ndef f(x):\n"
        "    return x < LIMIT\n"
    )
    (pkg / "constants.py").write_text("LIMIT = 1.0\n")
    (pkg / "compiled.py").write_text("jit = None\n")
    (pkg / "other.py").write_text("VALUE = 1\n")
    return pkg


def test_digest_follows_the_kernels_and_what_they_import(tmp_path):
    """The digest changes when a kernel module changes and when a module it imports (a
    constant compiled into it) changes, and not when an unrelated module does."""
    pkg = _package(tmp_path)
    first = kernel_sources_digest(pkg)
    (pkg / "other.py").write_text("VALUE = 2\n")
    assert kernel_sources_digest(pkg) == first
    (pkg / "constants.py").write_text("LIMIT = 2.0\n")
    second = kernel_sources_digest(pkg)
    assert second != first
    (pkg / "sub" / "kernel.py").write_text(
        (pkg / "sub" / "kernel.py").read_text().replace("x < LIMIT", "x <= LIMIT")
    )
    assert kernel_sources_digest(pkg) not in (first, second)


def test_the_section_kernel_is_cached_under_the_digest_directory():
    """numba keeps the compiled section kernel below kernel_cache_dir() (the digest of this
    package's kernel sources), not beside its source file."""
    from predictive_control.solvers.compiled.section import _plan_section

    cache_path = Path(_plan_section._cache._cache_path)
    assert kernel_cache_dir() in cache_path.parents
    assert kernel_cache_dir().name == kernel_sources_digest()


class _FakeWorker:
    """Stands in for the background compile process: records what it was given."""

    def __init__(self, names: list[str], returncode: int):
        self.names, self.returncode = names, returncode

    def wait(self) -> int:
        return self.returncode

    def poll(self) -> int:
        return self.returncode


def _fake_registry(monkeypatch, calls: list[str]) -> list[_FakeWorker]:
    """Two registered warm-ups, ``main`` (cold) and ``background`` (a background one),
    that record their calls; returns the list the started workers are appended to."""
    monkeypatch.setattr(compiled, "_warm_ups", {})
    monkeypatch.setattr(compiled, "_loaded", set())
    monkeypatch.setattr(compiled, "BACKGROUND_WARM_UPS", ("background",))
    monkeypatch.setattr(compiled, "_usable_cpus", lambda: 2)
    compiled.register_warm_up("main", lambda: calls.append("main"), cached=lambda: False)
    compiled.register_warm_up("background", lambda: calls.append("background"))
    return []


@pytest.mark.parametrize("returncode", [0, 1])
def test_a_cold_load_compiles_the_background_set_beside_and_still_loads_it(monkeypatch, returncode):
    """On a cold cache with 2 CPUs the background warm-ups go to a worker and this process
    runs the others first, then every background one (from the worker's cache; if the
    worker failed, compiled here): each warm-up runs once here, and all are loaded."""
    calls: list[str] = []
    workers = _fake_registry(monkeypatch, calls)
    monkeypatch.delenv(compiled.SERIAL_COMPILE_ENV, raising=False)

    def start(names):
        workers.append(_FakeWorker(names, returncode))
        return workers[-1]

    monkeypatch.setattr(compiled, "_start_worker", start)
    compiled.load_kernels()
    assert [w.names for w in workers] == [["background"]]
    assert calls == ["main", "background"]
    assert compiled.loaded_modules() == {"main", "background"}
    compiled.load_kernels()
    assert calls == ["main", "background"]


def test_the_serial_setting_and_a_warm_cache_start_no_worker(monkeypatch):
    """With PREDICTIVE_CONTROL_SERIAL_COMPILE set, or nothing to compile, every warm-up
    runs here in registration order and no worker starts."""
    for serial, cold in ((True, True), (False, False)):
        calls: list[str] = []
        _fake_registry(monkeypatch, calls)
        compiled._warm_ups["main"] = (compiled._warm_ups["main"][0], lambda cold=cold: not cold)
        if serial:
            monkeypatch.setenv(compiled.SERIAL_COMPILE_ENV, "1")
        else:
            monkeypatch.delenv(compiled.SERIAL_COMPILE_ENV, raising=False)
        monkeypatch.setattr(compiled, "_start_worker", lambda names: pytest.fail("a worker"))
        compiled.load_kernels()
        assert calls == ["main", "background"]


def test_the_worker_fills_the_cache_that_a_new_process_loads(tmp_path, monkeypatch):
    """The background worker, run on a cache of its own for one small kernel module
    (stacked_model), exits 0, and a new process on that cache, importing the package from
    where this process did, then loads the module's kernel without compiling it (numba's
    cache misses: 0, hits: at least one)."""
    monkeypatch.setenv("NUMBA_CACHE_DIR", str(tmp_path))
    worker = compiled._start_worker(["predictive_control.model.stacked_model"])
    assert worker is not None and worker.wait() == 0
    assert any(tmp_path.rglob("*copy_blocks*.nbi"))
    check = (
        f"import sys; sys.path.insert(0, {str(compiled.PACKAGE_ROOT.parent)!r})\n"
        "from predictive_control.model import stacked_model as s\n"
        "s.warm_up()\n"
        "st = s.copy_blocks.stats\n"
        "print(sum(st.cache_misses.values()), sum(st.cache_hits.values()))\n"
    )
    out = subprocess.run(
        [sys.executable, "-c", check], capture_output=True, text=True, check=True
    ).stdout.split()
    assert int(out[0]) == 0 and int(out[1]) >= 1


def test_the_worker_imports_the_package_this_process_runs(tmp_path, monkeypatch):
    """Started from a directory that holds another copy of the package (CI's pytest runs in
    the source checkout beside the installed package), the worker imports the copy this
    process imported, whose cache this process reads: here the other copy raises on import,
    and the worker still exits 0 and fills the cache."""
    other = tmp_path / "checkout" / "predictive_control"
    other.mkdir(parents=True)
    (other / "__init__.py").write_text("raise ImportError('the copy in the working directory')\n")
    monkeypatch.chdir(other.parent)
    monkeypatch.setenv("NUMBA_CACHE_DIR", str(tmp_path / "cache"))
    worker = compiled._start_worker(["predictive_control.model.stacked_model"])
    assert worker is not None and worker.wait() == 0
    assert any((tmp_path / "cache").rglob("*copy_blocks*.nbi"))
