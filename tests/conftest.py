"""Shared fixtures of the test suite."""

from __future__ import annotations

import pytest

from predictive_control.experiments.warmup import load_kernels


@pytest.fixture(scope="session", autouse=True)
def compiled_kernels():
    """Load (on a new machine: compile, ~45 s once) every compiled kernel before the first
    test, so that no test's figures or time include it."""
    load_kernels()
