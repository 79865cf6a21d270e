"""The kernels' cache directory: named by a digest of the kernel modules' sources, so that a
change to a kernel another one calls compiles the caller afresh too."""

from __future__ import annotations

from pathlib import Path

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
