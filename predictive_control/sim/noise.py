"""Measurement noise: what the controller sees is not the plant's state.

:class:`MeasurementNoise` adds zero-mean Gaussian noise of standard deviations
``q_std_rad`` and ``v_std_rad_s`` to the state the controller measures, never to the
plant's. One sample is drawn per plant step (a sensor read at the plant rate, 1 kHz by
default) from a seeded generator, and the same sample is added at the step start
(``update``) and at the step's RK4 stages (``torque``): within a step the measurement error
is that of the one reading. The configuration noise is added in the tangent space
(``pin.integrate``), so continuous joints stay on their unit circle.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from ..checks import integer, non_negative


@dataclass(frozen=True)
class MeasurementNoise:
    """Gaussian noise on the measured state.

    Attributes:
        q_std_rad: Standard deviation of each joint position reading [rad or m].
        v_std_rad_s: Standard deviation of each joint velocity reading [rad/s or m/s].
        seed: Seed of the generator (equal seeds give equal runs).
    """

    q_std_rad: float = 0.0
    v_std_rad_s: float = 0.0
    seed: int = 0

    def __post_init__(self) -> None:
        non_negative("noise_q", self.q_std_rad, "rad")
        non_negative("noise_v", self.v_std_rad_s, "rad/s")
        integer("seed", self.seed, minimum=0)

    @property
    def active(self) -> bool:
        """Whether any noise is added."""
        return self.q_std_rad > 0 or self.v_std_rad_s > 0

    def describe(self) -> dict[str, float | int]:
        """The noise for a result's meta."""
        return {"q_std_rad": self.q_std_rad, "v_std_rad_s": self.v_std_rad_s, "seed": self.seed}


class NoisySensor:
    """Draws one reading error per step and applies it to states.

    Args:
        noise: The noise.
        model: The Pinocchio model of the measured robot (tangent-space addition).
    """

    def __init__(self, noise: MeasurementNoise, model: pin.Model):
        self.noise = noise
        self._model = model
        self._euclidean = model.nq == model.nv
        self._rng = np.random.default_rng(noise.seed)
        self._dq = np.zeros(model.nv)
        self._dv = np.zeros(model.nv)

    def next_reading(self) -> None:
        """Draw the reading error of the next step (positions first, then velocities)."""
        nv = self._model.nv
        self._dq = self._rng.normal(0.0, self.noise.q_std_rad, nv)
        self._dv = self._rng.normal(0.0, self.noise.v_std_rad_s, nv)

    def measure(self, q: np.ndarray, v: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The measured (q, v) of a true state under the current reading error."""
        qm = q + self._dq if self._euclidean else pin.integrate(self._model, q, self._dq)
        return qm, v + self._dv
