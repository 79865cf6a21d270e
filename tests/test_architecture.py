"""The package's import graph: stages import only from stages before them, no circle."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

import predictive_control

PACKAGE = Path(predictive_control.__file__).resolve().parent

STAGES = (
    ("errors", "compiled", "checks"),
    ("model", "robots"),  # robots/: the bundled robot files (installed into the package)
    ("task",),
    ("problem",),
    ("solvers",),
    ("control",),
    ("sim",),
    ("identification",),  # reads sim results and runs the plant; viz plots its fit
    ("viz",),
    ("experiments",),
    ("cli",),
)
"""The pipeline, in order (docs/architecture.md): a module may import from its own stage
and the stages before it; the package's ``__init__`` (the public API) from all."""


def stage_of(module: str) -> int | None:
    head = module.split(".")[1] if module.count(".") else ""
    for rank, names in enumerate(STAGES):
        if head in names:
            return rank
    return None


def module_name(path: Path) -> str:
    parts = ["predictive_control", *path.relative_to(PACKAGE).with_suffix("").parts]
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def imports_of(path: Path) -> set[str]:
    """Every predictive_control module a file imports (module level or in functions)."""
    name = module_name(path)
    package = name if path.name == "__init__.py" else name.rsplit(".", 1)[0]
    found = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")
                base = base[: len(base) - node.level + 1]
                target = ".".join(base + ([node.module] if node.module else []))
            else:
                target = node.module or ""
            if target.startswith("predictive_control"):
                found.add(target)
                for alias in node.names:  # "from . import x" imports a submodule
                    candidate = f"{target}.{alias.name}"
                    if (PACKAGE.parent / (candidate.replace(".", "/") + ".py")).exists() or (
                        PACKAGE.parent / candidate.replace(".", "/") / "__init__.py"
                    ).exists():
                        found.add(candidate)
        elif isinstance(node, ast.Import):
            found |= {a.name for a in node.names if a.name.startswith("predictive_control")}
    return found


def graph() -> dict[str, set[str]]:
    return {module_name(p): imports_of(p) for p in PACKAGE.rglob("*.py")}


def test_no_module_imports_from_a_later_stage():
    """Every import goes to the same stage or an earlier one (the data flow)."""
    wrong = []
    for module, targets in graph().items():
        if module == "predictive_control":
            continue
        own = stage_of(module)
        for target in targets:
            other = stage_of(target)
            if other is not None and own is not None and other > own:
                wrong.append(f"{module} -> {target}")
    assert not wrong, "\n".join(sorted(wrong))


def test_every_module_has_a_stage():
    """No module outside the stages (a new folder must be placed in the pipeline)."""
    homeless = [m for m in graph() if m != "predictive_control" and stage_of(m) is None]
    assert not homeless, homeless


def test_no_import_circle():
    """The module graph is acyclic (depth-first search for a back edge)."""
    edges = graph()
    modules = set(edges)

    def resolve(target: str) -> str | None:
        while target and target not in modules:
            target = target.rsplit(".", 1)[0] if "." in target else ""
        return target or None

    state: dict[str, int] = {}
    path: list[str] = []

    def visit(node: str) -> list[str] | None:
        state[node] = 1
        path.append(node)
        for target in sorted(edges[node]):
            nxt = resolve(target)
            if nxt is None or nxt == node or nxt == "predictive_control":
                continue
            # a package's __init__ importing its own submodules is not a circle
            if nxt.startswith(node + "."):
                continue
            if state.get(nxt) == 1:
                return [*path[path.index(nxt) :], nxt]
            if nxt not in state:
                cycle = visit(nxt)
                if cycle:
                    return cycle
        path.pop()
        state[node] = 2
        return None

    for module in sorted(modules):
        if module not in state:
            cycle = visit(module)
            assert cycle is None, " -> ".join(cycle)


def test_every_package_directory_ships_in_the_wheel():
    """pyproject.toml lists the packages by hand; a subpackage missing there installs
    fine in editable mode and breaks every non-editable install (the CI's)."""
    tomllib = pytest.importorskip("tomllib")
    root = Path(__file__).resolve().parents[1]
    config = tomllib.loads((root / "pyproject.toml").read_text())
    listed = set(config["tool"]["setuptools"]["packages"])
    source = root / "predictive_control"
    on_disk = {
        ".".join(("predictive_control", *init.parent.relative_to(source).parts))
        for init in source.rglob("__init__.py")
    }
    assert on_disk - listed == set(), "add these to [tool.setuptools] packages in pyproject.toml"
    assert "predictive_control.robots" in listed


CONTRACT_OBJECTS = {"controller", "ctrl", "plant", "sim_plant", "self.controller", "self.plant"}
"""Names under which the loop, the experiments and the command line hold a controller or a
plant: what they use of them is declared in the contracts (control/contract.py,
sim/plant_contract.py), never looked up by name."""


def _name(node: ast.AST) -> str:
    if isinstance(node, ast.Name):
        return node.id
    if isinstance(node, ast.Attribute):
        return f"{_name(node.value)}.{node.attr}"
    return ""


def test_no_contract_member_is_looked_up_by_name():
    """No getattr/hasattr on a controller or a plant in sim/, experiments/ or cli/ (but the
    one check of simulate that names what a controller lacks)."""
    found = []
    for folder in ("sim", "experiments", "cli"):
        for path in (PACKAGE / folder).rglob("*.py"):
            for node in ast.walk(ast.parse(path.read_text())):
                if (
                    isinstance(node, ast.Call)
                    and isinstance(node.func, ast.Name)
                    and node.func.id in ("getattr", "hasattr")
                    and node.args
                    and _name(node.args[0]) in CONTRACT_OBJECTS
                ):
                    found.append(f"{path.relative_to(PACKAGE)}:{node.lineno}")
    allowed = {"sim/simulator.py"}  # the contract check before the run (CONTROLLER_MEMBERS)
    assert [f for f in found if f.split(":")[0] not in allowed] == [], found


MODULE_LINES_MAX = 500
"""A module longer than this says why in its docstring (a line with "long because")."""


def test_long_modules_say_why():
    """One noun per module, ~300 lines: a module over 500 lines carries its reason."""
    long = []
    for path in PACKAGE.rglob("*.py"):
        text = path.read_text()
        if text.count("\n") > MODULE_LINES_MAX:
            doc = ast.get_docstring(ast.parse(text)) or ""
            if "long because" not in doc:
                long.append(f"{path.relative_to(PACKAGE)} ({text.count(chr(10))} lines)")
    assert not long, long
