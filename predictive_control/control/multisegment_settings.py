"""The multi-segment controller's settings (:class:`MultiSegmentSettings`), their checks
and the choices they take; the controller is :mod:`.multisegment`."""

from __future__ import annotations

from dataclasses import dataclass

from ..checks import boolean, integer, non_negative, one_of, positive
from ..errors import SettingsError
from .settings import RecedingHorizonSettings

LINEARISATION_POINTS = ("previous_plan", "end_average", "measured")
MAX_SEGMENT_GROWTH = 20.0
"""Largest h rho(A_k) of a segment: its fastest Euler-Lagrange mode (eigenvalue of A_k
of largest modulus rho [1/s]) grows by e^(h rho) over one segment, and the junction
system has to resolve that growth beside the decaying modes in double precision.
Measured on the fully actuated xArm7 of example-robot-data (0.17 kg last link, default
weights; rho = 2200 1/s at rest): h rho = 27 (K = 32) tracks a 5 cm half circle at
0.002 mm RMS, 31 (K = 28) and above diverge from the first plan. The UR10 runs at 14,
the Panda at 2.6, the 3DoF benchmark arm at 0.3 (K = 16, H = 0.4 s)."""


SEGMENT_SOLVERS = ("compiled", "dichotomy")
"""The multi-segment section's solvers (MultiSegmentSettings.segment_solver)."""
AFFINE_TERMS = ("point", "plan")
"""Where the linear models' constant terms come from (``MultiSegmentSettings.affine_terms``)."""
TORQUE_BOUNDS = ("penalty", "hard")
"""How an active torque limit enters the plan (``MultiSegmentSettings.torque_bounds``)."""


@dataclass(frozen=True)
class MultiSegmentSettings(RecedingHorizonSettings):
    """Settings of the multi-segment controller; the shared ones (weights, horizon H,
    application interval, basis on each segment, regularisation, torque limits) are those
    of :class:`~predictive_control.control.settings.RecedingHorizonSettings`.

    Attributes:
        segments: Number of segments K.
        linearisation: "previous_plan" (middle of each segment on the shifted previous
            plan), "end_average" (mean of the previous plan's states at the segment's
            ends, unshifted; cheaper) or "measured" (every segment at the measured state).
        terminal_weight_s: Terminal cost ``terminal_weight_s * |w_r E_r(H)|^2`` [s]. It
            changes the end condition (17) to p0 + d(terminal)/dy = 0. The default 0.01 s
            is the end weight of the Crocoddyl peer problem (10 ms nodes, terminal weight
            multiplied by dt): the same cost as the peer. 0 is the paper's free end.
        consistency_tol_rad: When the new plan's mid-segment configurations differ from the
            linearisation points by more than this [rad], the linear models are invalid:
            the section is linearised again along the new plan (a Gauss-Newton step), and
            if that does not converge, solved at its points within a trust region
            (:mod:`~predictive_control.control.consistency`).
        max_relinearisations: At most this many Gauss-Newton steps per section (0
            disables).
        trust_steps: At most this many trust-region steps per section (0 disables).
        trust_weight: Weight w_t [1/rad] of the first trust-region step's rows
            w_t (y - y_k); each further step's is ten times the last. The default 1 is
            the posture weight of a redundant arm (DEFAULT_W_POSTURE).
        w_torque_rate: Weight w_d of the torque rate in E [s/(N m)] (0: none). With it the
            torque is a variable of the section problem that starts from the torque applied
            so far (:mod:`predictive_control.problem.torque_rate`): no jump at section
            starts. Torque limits are then applied by clipping only.
        limit_weight: Penalty weight w_lim [1/(N m)] of an active torque limit
            (:mod:`~predictive_control.control.torque_limits`).
        max_limit_iterations: At most this many re-plans per section to update the
            active sets of the torque and joint limits
            (:mod:`~predictive_control.control.joint_limits`).
        joint_velocity_rows: Plan with the joint velocity limits too (their penalty rows).
            False: the velocity limits are checked (before the run and in its status) but
            not planned with; the xArm7 of example-robot-data, whose wrist moves at 7 rad/s
            against its 3.14 on a fast half circle, diverges with them and runs (status
            ``limit``) without (docs/own_loop.md).
        disturbance_observer: As in the shared settings, but on by default here: on the
            nominal benchmark it changes the figures by < 2 %, under +-20 % stiffness or
            payload error it keeps the error within 1.2x of the nominal run (README).
        segment_solver: "compiled": the segments' solutions from their start states (the
            compiled kernels; a segment's fastest mode must grow by at most
            e^MAX_SEGMENT_GROWTH); "dichotomy": from each segment's stable/unstable
            dichotomy (:mod:`~predictive_control.solvers.compiled_dichotomy`, compiled;
            its numpy reference :mod:`~predictive_control.solvers.dichotomy`), whatever
            its fast modes, for stiff passive chains.
        torque_bounds: How the plan holds an active torque limit: "penalty" (rows
            ``limit_weight (tau - tau_max)``, the default) or "hard" (the torque on the
            edge as a constraint row of the segment, :mod:`~predictive_control.solvers.
            hard_torque`; its active set drops a bound by its multiplier's sign).
        limit_relinearisation: Linearise each re-plan of the limits' active sets at the
            mid-segment states of the plan before it (a Gauss-Newton step per active-set
            change) instead of at the section's points (experimental, off by default;
            with hard bounds it needs more ``max_limit_iterations`` than the default:
            docs/guide/limits.md).
        affine_terms: The constant terms of each segment's linear models: "point" (the
            first-order Taylor constants at the segment's point, the paper's Eqs.
            (20)-(27)) or "plan" (the Jacobians still the point's, the constants such that
            the models equal the nonlinear rows along the shifted previous plan, sampled
            and fitted on the basis: :mod:`~predictive_control.problem.plan_offsets`; a
            plan's accuracy then follows the basis and the segments rather than the
            number of linearisations). "plan" needs ``linearisation="previous_plan"``, no
            torque-rate penalty, and a segment length that a whole fraction of
            ``dt_apply_s`` divides. Off by default (measured on the flexible arm only:
            H 0.1 s, K 1, poly5 tracks at 0.0004 / 0.0011 mm against 0.0013 / 0.0026 mm
            with K 8 and the points' constants, docs/results/suites.md; on the 3DoF
            benchmark's defaults 3.341 against 3.351 mm at 9x the plan time, its samples
            beyond segment 0 taken state by state).
    """

    segments: int = 16
    linearisation: str = "previous_plan"
    terminal_weight_s: float = 0.01
    consistency_tol_rad: float = 0.05
    max_relinearisations: int = 2
    trust_steps: int = 3
    trust_weight: float = 1.0
    w_torque_rate: float = 0.0
    limit_weight: float = 20.0
    max_limit_iterations: int = 3
    joint_velocity_rows: bool = True
    disturbance_observer: bool = True
    segment_solver: str = "compiled"
    torque_bounds: str = "penalty"
    limit_relinearisation: bool = False
    affine_terms: str = "point"

    def __post_init__(self) -> None:
        super().__post_init__()
        for name in ("max_relinearisations", "max_limit_iterations", "trust_steps"):
            integer(name, getattr(self, name), minimum=0)
        positive("consistency_tol_rad", self.consistency_tol_rad, "rad")
        positive("trust_weight", self.trust_weight, "1/rad")
        if not 1 <= integer("segments", self.segments, minimum=1) <= 512:
            raise SettingsError("segments", self.segments, "an integer in [1, 512]")
        one_of("linearisation", self.linearisation, LINEARISATION_POINTS)
        non_negative("terminal_weight_s", self.terminal_weight_s, "s")
        non_negative("w_torque_rate", self.w_torque_rate, "s/(N m)")
        boolean("joint_velocity_rows", self.joint_velocity_rows)
        boolean("limit_relinearisation", self.limit_relinearisation)
        positive("limit_weight", self.limit_weight)
        one_of("segment_solver", self.segment_solver, SEGMENT_SOLVERS)
        one_of("torque_bounds", self.torque_bounds, TORQUE_BOUNDS)
        one_of("affine_terms", self.affine_terms, AFFINE_TERMS)
        if self.affine_terms == "plan" and self.linearisation != "previous_plan":
            raise SettingsError(
                "affine_terms", self.affine_terms,
                'it needs the previous plan\'s motion: use linearisation="previous_plan"',
            )  # fmt: skip
        if self.affine_terms == "plan" and self.w_torque_rate > 0:
            raise SettingsError(
                "affine_terms", self.affine_terms,
                '"point" with a torque-rate penalty (w_torque_rate > 0): "plan" does not cover it',
            )  # fmt: skip

    @property
    def segment_s(self) -> float:
        """Segment length h = H / K [s]."""
        return self.horizon_s / self.segments
