"""The compiled multi-segment section solve (numba), split by concern: small dense
algebra (:mod:`.dense`), segment exponentials (:mod:`.expm`; from a few columns and the
shift structure of the augmented matrices, :mod:`.shift_flow`), the Euler-Lagrange system
(:mod:`.euler_lagrange`; with a torque-rate penalty :mod:`.torque_rate`), the junction
system (:mod:`.junction`) and the whole section (:mod:`.section`); the section by each
segment's dichotomy (:mod:`.dichotomy`, on LAPACK's Schur routines: :mod:`.lapack`).
:func:`warm_up` loads (or, the first time on a machine, compiles) them.
"""

from ...compiled import register_warm_up
from ...errors import SingularSystemError
from .dichotomy import (
    SCHUR_FAILED,
    DichotomySection,
    dichotomy_chain,
    dichotomy_matrix,
    dichotomy_section,
)
from .elimination import solve_junctions, solve_junctions_blocked
from .euler_lagrange import OK, SINGULAR_JUNCTION, SINGULAR_KKT, euler_lagrange
from .expm import (
    balance,
    balanced_stack,
    expm_balanced,
    propagate,
    propagate_chain,
    segment_flow,
    segment_flow_batched,
    states_in_segments,
    states_within,
    states_within_batched,
)
from .junction import junction_blocks, junction_rows
from .limit_samples import samples_leave_edges
from .section import (
    CompiledPlan,
    SegmentData,
    compiled_here,
    plan_section,
    plan_torque_rate_section,
)
from .shift_flow import segment_flow_shifted, shared_segment_flow
from .torque import torque_samples
from .torque_rate import TorqueRateData, torque_rate_system

__all__ = [
    "OK",
    "SCHUR_FAILED",
    "SINGULAR_JUNCTION",
    "SINGULAR_KKT",
    "CompiledPlan",
    "DichotomySection",
    "SegmentData",
    "TorqueRateData",
    "balance",
    "balanced_stack",
    "compiled_here",
    "dichotomy_chain",
    "dichotomy_matrix",
    "dichotomy_section",
    "euler_lagrange",
    "expm_balanced",
    "junction_blocks",
    "junction_rows",
    "plan_section",
    "plan_torque_rate_section",
    "propagate",
    "propagate_chain",
    "raise_for_status",
    "samples_leave_edges",
    "segment_flow",
    "segment_flow_batched",
    "segment_flow_shifted",
    "shared_segment_flow",
    "solve_junctions",
    "solve_junctions_blocked",
    "states_in_segments",
    "states_within",
    "states_within_batched",
    "torque_rate_system",
    "torque_samples",
]


def raise_for_status(status: int, segment: int, t: float, system: str) -> None:
    """Raise the error a section kernel's status means (nothing for :data:`OK`).

    Args:
        status: The kernel's status (:data:`SINGULAR_KKT`: segment ``segment``'s
            Euler-Lagrange system; any other but OK: the junction system).
        segment: The segment the kernel stopped at.
        t: The section's start [s].
        system: Which junction system, for the message ("multi-segment", "dichotomy").
    """
    if status == OK:
        return
    if status == SINGULAR_KKT:
        raise SingularSystemError(
            f"A_z,ho (Eq. (36)) of segment {segment} is singular",
            time_s=t,
            hint="check that M_u has full row rank and that w_tau > 0",
        )
    raise SingularSystemError(
        f"the {system} junction system is singular or gave a non-finite solution",
        time_s=t,
        hint="use fewer segments or a longer application interval",
    )


def warm_up() -> None:
    """Load (the first time on a machine: compile) the section kernels and the plan's
    evaluation kernels, on a small synthetic section (the argument types of a run:
    C-contiguous float64 arrays, Python floats)."""
    import numpy as np

    from .limit_samples import warm_up as limit_samples_warm_up
    from .synthetic import synthetic_section

    arrays, seg, rng = synthetic_section()
    K, f, p = arrays.alpha_E.shape[0], arrays.alpha_E.shape[2], arrays.alpha_g.shape[1]
    n = seg.D.shape[0]

    def r(*shape):
        return rng.standard_normal(shape)

    plan = plan_section(arrays, seg)
    plan_section(arrays, seg, np.zeros((K, p), dtype=np.bool_))  # the hard torque bounds'
    m = 1  # the torque-rate variant on the same section (f = 2 DoF, one motor)
    M = np.tile(np.eye(f), (K, 1, 1))
    rate = TorqueRateData(M, r(K, f, f), r(K, f, f), r(f, m), np.arange(2, dtype=np.int64),
                          1.0, 0.1, r(m), r(n))  # fmt: skip
    plan_torque_rate_section(arrays, rate, seg)
    states_in_segments(plan.aug, plan.starts, np.full(K, 0.01), plan.balance)
    propagate(plan.aug[0], plan.starts[0], 0.01, plan.balance)
    torque_samples(r(1, f), r(K, f, f), r(K, f, f), r(K, f, f), r(K, f), plan.starts,
                   plan.starts, plan.flow, 2, 1, 0)  # fmt: skip
    balance(np.eye(3))
    limit_samples_warm_up()


def warm_up_dichotomy() -> None:
    """Load (the first time on a machine: compile, ~40 s) the compiled dichotomy's kernels
    and their LAPACK wrappers on the same synthetic section; registered on its own, so that
    a cold compile can build it in a second process (:data:`...compiled.BACKGROUND_WARM_UPS`)."""
    from .dichotomy import warm_up as dichotomy_warm_up
    from .lapack import warm_up as lapack_warm_up
    from .synthetic import synthetic_section

    arrays, seg, _ = synthetic_section()
    lapack_warm_up()
    dichotomy_warm_up(arrays, seg.D)


register_warm_up(__name__, warm_up, cached=compiled_here)
register_warm_up(f"{__name__}.dichotomy", warm_up_dichotomy)
