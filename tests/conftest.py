"""Shared fixtures of the test suite, and its tiers.

Tiers: ``pytest`` runs everything (< 10 minutes on 2 cores); ``pytest -m quick`` the
tests that are neither ``slow`` nor ``browser`` (every test is marked ``quick`` here
unless it carries one of those), for the edit-test loop.
"""

from __future__ import annotations

import warnings

import numpy as np
import pytest
from hypothesis import settings as hypothesis_settings

from predictive_control import PartitionedDynamics, PassiveJoint, TrackingTask, load_robot
from predictive_control.experiments.benchmark_arms import load_benchmark
from predictive_control.experiments.warmup import load_kernels

hypothesis_settings.register_profile("deterministic", derandomize=True)
hypothesis_settings.load_profile("deterministic")
"""Property tests draw the same examples on every run and machine (a CI run must not find
a new failing example by chance); their budgets are set per test."""


def pytest_collection_modifyitems(config, items):
    """Everything that is not slow and needs no browser belongs to the quick tier."""
    for item in items:
        if not any(item.get_closest_marker(m) for m in ("slow", "browser")):
            item.add_marker(pytest.mark.quick)


@pytest.fixture(scope="session", autouse=True)
def compiled_kernels():
    """Load (on a new machine: compile, ~2-3 min once) every compiled kernel before the first
    test, so that no test's figures or time include it."""
    load_kernels()


def benchmark_arm(name: str):
    """(benchmark problem, its dynamics, the TCP task) of a benchmark arm."""
    bench = load_benchmark(name)
    return bench, bench.dynamics, TrackingTask(bench.trajectory)


@pytest.fixture(scope="module")
def arm3():
    """The 3DoF benchmark arm: (problem, dynamics, task)."""
    return benchmark_arm("3dof")


@pytest.fixture(scope="module", params=["3dof", "4dof"])
def arm(request):
    """Each benchmark arm: (problem, dynamics, task)."""
    return benchmark_arm(request.param)


@pytest.fixture(scope="module")
def ur5():
    """A UR5 with two passive wrist springs, gravity on (the README's example):
    (robot, dynamics, q0)."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        robot = load_robot(
            "ur5",
            passive=[
                PassiveJoint("wrist_1_joint", 20.0, 1.0, -1.8),
                PassiveJoint("wrist_2_joint", 10.0, 0.5, -1.57),
            ],
        )
    return robot, PartitionedDynamics(robot), np.array([0.0, -1.2, 1.5, -1.8, -1.57, 0.0])
