"""Measured against predicted generalised force, per equation of the fit.

For a passive joint's equation the measured series is the spring-damper torque the motion
needed (``M q'' + h`` on its row, with the identified inertias) and the prediction the
identified law ``-k (q - q_rest) - c q'``; for a motor-driven joint the applied torque and
the torque the identified model needs for the motion. Both come from the fit's rows
(after the filters), so that their difference is the fit's residual.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class FitSeries:
    """Measured against predicted generalised force per equation (time on axis 0).

    Attributes:
        t: Times [s], shape (n,).
        names: The equations' joints, (R,).
        passive: Whether each equation is a passive joint's (spring-damper torque) or a
            motor's (motor torque), (R,).
        measured: Passive: the spring-damper torque the motion needed; motor: the applied
            torque [N m], shape (n, R).
        predicted: Passive: the identified spring-damper law; motor: the torque the
            identified model needs for the motion, shape (n, R).
        nominal: The same predictions with the model's nominal values, shape (n, R).
    """

    t: np.ndarray
    names: tuple[str, ...]
    passive: tuple[bool, ...]
    measured: np.ndarray
    predicted: np.ndarray
    nominal: np.ndarray


def fit_series(result) -> FitSeries:
    """The series of an identification (an
    :class:`~predictive_control.identification.estimates.IdentificationResult`)."""
    reg, motion, rows = result.regressor, result.motion, result.regressor.rows
    residual = result.y - np.einsum("nrp,p->nr", result.A, result.x)
    residual_nominal = result.y - result.A @ reg.nominal
    passive_rows = np.all(result.robot.H[rows] == 0, axis=1)
    spring = reg.passive_torque(result.x, motion.q, motion.v)[:, rows]
    spring_nominal = reg.passive_torque(reg.nominal, motion.q, motion.v)[:, rows]
    motor = (motion.tau @ result.robot.H.T)[:, rows]
    measured = np.where(passive_rows, spring - residual, motor)
    predicted = np.where(passive_rows, spring, motor - residual)
    nominal = np.where(passive_rows, spring_nominal, motor - residual_nominal)
    names = result.robot.joint_names_by_velocity
    return FitSeries(
        t=motion.t, names=tuple(names[r] for r in rows),
        passive=tuple(bool(p) for p in passive_rows), measured=measured,
        predicted=predicted, nominal=nominal,
    )  # fmt: skip


def fit_quality(series: FitSeries) -> list[dict[str, float | str]]:
    """Per equation: the residual RMS [N m], the measured series' RMS and R^2."""
    s = series
    out = []
    for r, name in enumerate(s.names):
        res = s.measured[:, r] - s.predicted[:, r]
        spread = float(np.var(s.measured[:, r]))
        out.append(
            {
                "joint": name,
                "equation": "spring-damper" if s.passive[r] else "motor",
                "residual_rms": float(np.sqrt(np.mean(res**2))),
                "measured_rms": float(np.sqrt(np.mean(s.measured[:, r] ** 2))),
                "r2": float(1.0 - np.mean(res**2) / spread) if spread > 0 else float("nan"),
            }
        )
    return out
