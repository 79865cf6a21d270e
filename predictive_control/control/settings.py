"""The settings both predictive controllers share (the paper's Table 3 defaults).

:class:`RecedingHorizonSettings` holds what the paper's controller and the multi-segment
controller have in common: the weights of the paper's two terms, the application interval
and horizon, the basis, how the torque is evaluated, the regularising terms' weights (left
open here and chosen per robot by :mod:`~predictive_control.control.section_cost`), torque
limits, computation delay and disturbance observer. Every value is checked when the
settings are made, so a wrong one is refused before any run.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field

import numpy as np

from ..checks import boolean, non_negative, one_of, positive, real
from ..errors import SettingsError, SettingsTypeError
from ..problem.basis import TimeBasis
from ..problem.costs import Weights

TORQUE_EVALUATIONS = ("planned", "linear")


@dataclass(frozen=True)
class RecedingHorizonSettings:
    """Settings both predictive controllers share.

    Attributes:
        w_r: Weight of the tracking error [1/m].
        w_tau: Weight of the actuator torques [1/(N m)].
        dt_apply_s: Application (re-planning) interval Delta t_a [s].
        horizon_s: Horizon Delta t_e (H) [s].
        basis: Function system phi.
        torque_evaluation: "planned": Eq. (5) on the planned (q_i, q_i', q_i'');
            "linear": the linearised torque rows of E (Eq. (26)) divided by w_tau.
        w_posture: Posture weight w_q [1/rad] on every joint, towards
            ``posture_reference``; None: :data:`DEFAULT_W_POSTURE` on a redundant arm
            (more motors than task outputs), else 0.
        w_velocity: Joint-velocity weight w_v [s/rad] on every joint; None:
            :data:`DEFAULT_W_VELOCITY` on a redundant arm (capped on light joints,
            :data:`MAX_VELOCITY_MODE_RATE`), else 0.
        posture_reference: q_ref [rad] of the posture term (nq values); None: the
            configuration the run starts from.
        static_effort: Penalise the torque above static equilibrium, tau - tau_s(q),
            instead of tau; None: on when gravity or springs load the motors.
        torque_limits: Joint-torque limits [N m at the joint] by joint name, overriding
            the robot file's (``Robot.motor_limits``: URDF ``<limit effort>``, MJCF motor
            ranges; absent: unlimited).
        delay_s: Computation delay [s]: each plan applies from the measurement time plus
            this, computed from the state predicted over it (0: none).
        disturbance_observer: Estimate the generalised force the model misses from the
            measured motion and include it in the plans (offset-free tracking under
            model error).
        observer_gain: Gain of that estimate's integral action per section (0, 1].
        observer_window_s: Time window the estimate is fitted over [s] (longer: less
            sensitive to measurement noise, slower to follow a changing force).
    """

    w_r: float = 2000.0
    w_tau: float = 1.0
    dt_apply_s: float = 0.005
    horizon_s: float = 0.4
    basis: TimeBasis = field(default_factory=TimeBasis)
    torque_evaluation: str = "planned"
    w_posture: float | None = None
    w_velocity: float | None = None
    posture_reference: tuple[float, ...] | None = None
    static_effort: bool | None = None
    torque_limits: Mapping[str, float] | None = None
    delay_s: float = 0.0
    disturbance_observer: bool = False
    observer_gain: float = 0.5
    observer_window_s: float = 0.02

    def __post_init__(self) -> None:
        for name, unit in (("w_r", "1/m"), ("w_tau", "1/(N m)"), ("dt_apply_s", "s"),
                           ("horizon_s", "s")):  # fmt: skip
            positive(name, getattr(self, name), unit)
        if self.horizon_s < self.dt_apply_s:
            raise SettingsError(
                "horizon_s",
                self.horizon_s,
                f"the horizon must not be shorter than the application interval "
                f"dt_apply_s={self.dt_apply_s}",
            )
        if not isinstance(self.basis, TimeBasis):
            raise SettingsTypeError("basis", self.basis, "a TimeBasis")
        one_of("torque_evaluation", self.torque_evaluation, TORQUE_EVALUATIONS)
        for name, unit in (("w_posture", "1/rad"), ("w_velocity", "s/rad")):
            if getattr(self, name) is not None:  # None: chosen per robot
                non_negative(name, getattr(self, name), unit)
        non_negative("delay_s", self.delay_s, "s")
        positive("observer_window_s", self.observer_window_s, "s")
        if not 0 < real("observer_gain", self.observer_gain) <= 1:
            raise SettingsError("observer_gain", self.observer_gain, "a gain in (0, 1]")
        boolean("disturbance_observer", self.disturbance_observer)
        if self.static_effort is not None:  # None: on when gravity or springs load the motors
            boolean("static_effort", self.static_effort)
        if self.posture_reference is not None:
            ref = np.asarray(self.posture_reference, dtype=float)
            if ref.ndim != 1 or not np.all(np.isfinite(ref)):
                raise SettingsError(
                    "posture_reference", self.posture_reference, "finite joint values [rad]"
                )
            object.__setattr__(self, "posture_reference", tuple(float(x) for x in ref))
        if self.torque_limits is not None:
            limits = dict(self.torque_limits)
            for joint, value in limits.items():
                positive(f"torque_limits[{joint!r}]", value, "N m (inf: none)", allow_inf=True)
            object.__setattr__(self, "torque_limits", limits)

    @property
    def weights(self) -> Weights:
        """The paper's W of Eq. (9) (the regularising terms are resolved per robot)."""
        return Weights(self.w_r, self.w_tau)
