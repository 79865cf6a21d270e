"""Rounding bounds the tests' tolerances are built from, so that each says what it bounds.

The compiled kernels are built with fast-math (reassociation, fused multiply-adds) for
whatever CPU runs them, so two paths that compute the same quantity may round differently
on another machine. A tolerance therefore bounds the rounding of the computation it
checks, not a figure measured on one CPU:

* a sum of n products, in any order and with or without fused multiply-adds, is off by
  at most n x eps x the sum of the terms' magnitudes (the standard gamma_n bound);
* a linear solve is off by at most its condition number x n x eps, relative;
* a quantity that cancels (a result much smaller than its terms) is compared relative to
  its terms' magnitudes, or its bound carries the growth (terms / result).

:data:`MARGIN` covers what the bounds leave out (the few operations around the sums). The
suite is run again with kernels built for a generic x86-64 CPU (``.ci/run``), so that a
tolerance tighter than its bound fails on any machine.
"""

from __future__ import annotations

import numpy as np

EPS = float(np.finfo(float).eps)
"""Machine epsilon of float64 (2.2e-16): twice the unit roundoff."""
MARGIN = 10.0
"""Factor over the leading-order bounds below."""


def sum_bound(n: int, growth: float = 1.0) -> float:
    """Relative rounding of a sum of ``n`` products, any order, FMA or not, times
    ``growth`` (the terms' magnitudes over the result's; 1 when nothing cancels)."""
    return MARGIN * n * EPS * max(growth, 1.0)


def solve_bound(condition: float, n: int) -> float:
    """Relative error of an n x n linear solve (Gaussian elimination with pivoting, or
    another order of the same elimination) with the given condition number."""
    return MARGIN * n * EPS * max(condition, 1.0)


def flow_bound(plan) -> float:
    """Relative rounding a plan's states carry at its segments' ends (and so its residuals
    in the reference equations: corners, end and constraint rows, the junction system).

    A state at a segment's end is the segment's flow e^{h A} times its start. Each entry of
    the flow sums at most MAX_TAYLOR_TERMS products of nz-long dot products of the balanced
    matrix, so it errs by at most MAX_TAYLOR_TERMS x nz x eps x the flow's largest
    balanced entry (its growth e^{h rho}), whatever the CPU's vector width, FMA or order.

    Args:
        plan: A multi-segment or sub-interval plan (``balance``, ``flow``, ``nz``).
    """
    from predictive_control.solvers.compiled.expm import MAX_TAYLOR_TERMS

    d, nz = plan.balance, plan.nz
    flows = plan.flow[:, :nz, :nz] * d[None, None, :nz] / d[None, :nz, None]
    growth = max(1.0, float(np.abs(flows).max()))
    return sum_bound(MAX_TAYLOR_TERMS * nz, growth)


__all__ = ["EPS", "MARGIN", "flow_bound", "solve_bound", "sum_bound"]
