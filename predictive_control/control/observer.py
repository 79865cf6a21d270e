"""A disturbance observer: the generalised force the controller's model misses.

The plant obeys ``M q'' + h = H tau + d`` (Eq. (1) with a force d the model lacks: a
softer spring, a heavier payload, friction). At every plant step the controller sees the
state (t_j, q_j, v_j), knows the torque tau_j it applied and the estimate d_j its plan
assumed; the model's acceleration there, a_j = q''(q_j, v_j, tau_j, d_j) (ABA), integrated
along the run (trapezoidal rule), predicts the velocity, and the measured velocity drifts
from that prediction by M^-1 (d - d_j) per second. A straight-line fit of the drift
e_j = v_j - int_0^{t_j} a dt over the last ``window_s`` (its slope s; the intercept takes
the noise of the samples) gives the integral-action update ``d <- mean(d_j) + gain M(q) s``
at every re-planning instant. The plan's own prediction is not used: its linearisation
error would be taken for a model error.

The per-step work (one ABA, one ring-buffer write) is the sensor processing of a real
controller; the fit at a re-planning instant is one compiled call over ~20 samples.
"""

from __future__ import annotations

import numpy as np

from ..compiled import jit, jit_exact, register_warm_up
from ..model.dynamics import PartitionedDynamics


class DisturbanceObserver:
    """The estimate of d from the states seen at every plant step.

    Args:
        dynamics: The controller's model.
        window_s: Time window of the fit [s].
        gain: Integral-action gain per update, (0, 1].
        step_s: The plant step [s] (sizes the ring buffer).
    """

    def __init__(self, dynamics: PartitionedDynamics, window_s: float, gain: float, step_s: float):
        self.dynamics, self.window_s, self.gain = dynamics, float(window_s), float(gain)
        f = dynamics.nv
        capacity = int(np.ceil(window_s / step_s)) + 3
        self._t = np.full(capacity, -np.inf)
        self._drift = np.zeros((capacity, f))
        self._used = np.zeros((capacity, f))
        self.reset()

    def reset(self) -> None:
        """Forget every sample; the estimate is zero."""
        self._t[:] = -np.inf
        self._next = 0
        self._integral = np.zeros(self.dynamics.nv)
        self._t_last = -np.inf  # (no sample yet)
        self._a_last = np.zeros(self.dynamics.nv)
        self.estimate = np.zeros(self.dynamics.nv)
        """The current estimate of d [N m], shape (f,)."""

    def sample(
        self, t: float, q: np.ndarray, v: np.ndarray, tau: np.ndarray, used: np.ndarray
    ) -> None:
        """One plant step's measurement: state, applied torque, the estimate in use."""
        t_last = self._t_last
        if t <= t_last:
            return  # (one sample per time)
        a = self.dynamics.forward_dynamics(q, v, tau, used)
        i = self._next
        first = t_last == -np.inf
        _record(0.0 if first else 0.5 * (t - t_last), first, t, a, self._a_last, v, used,
                self._integral, self._t, self._drift, self._used, i)  # fmt: skip
        self._t_last = t
        self._next = (i + 1) % self._t.size

    def update(self, t: float, q: np.ndarray) -> np.ndarray:
        """The integral-action update from the samples of the last window (fewer than
        three: the estimate stays); returns the estimate [N m]."""
        slope, used, count = _window_fit(self._t, self._drift, self._used, t - self.window_s)
        if count >= 3:
            self.estimate = used + self.gain * (self.dynamics.mass_matrix(q) @ slope)
        return self.estimate


@jit
def _window_fit(times, drift, used, t_min):
    """Least-squares slope of ``drift`` against ``times`` and the mean of ``used`` over
    the samples with t >= t_min (ring-buffer order does not matter).

    Returns:
        (slope (f,), mean used (f,), number of samples).
    """
    f = drift.shape[1]
    count, t_mean = 0, 0.0
    for i in range(times.shape[0]):
        if times[i] >= t_min - 1e-9:
            count += 1
            t_mean += times[i]
    slope, mean_used = np.zeros(f), np.zeros(f)
    if count < 3:
        return slope, mean_used, count
    t_mean /= count
    e_mean = np.zeros(f)
    sxx = 0.0
    for i in range(times.shape[0]):
        if times[i] >= t_min - 1e-9:
            x = times[i] - t_mean
            sxx += x * x
            for j in range(f):
                e_mean[j] += drift[i, j]
                mean_used[j] += used[i, j]
    for j in range(f):
        e_mean[j] /= count
        mean_used[j] /= count
    for i in range(times.shape[0]):
        if times[i] >= t_min - 1e-9:
            x = times[i] - t_mean
            for j in range(f):
                slope[j] += x * (drift[i, j] - e_mean[j])
    for j in range(f):
        slope[j] /= sxx
    return slope, mean_used, count


@jit_exact
def _record(half_dt, first, t, a, a_last, v, used, integral, times, drift, used_rows, i):
    """A sample's ring-buffer row i: the trapezoidal step ``integral += half_dt (a +
    a_last)`` (``half_dt`` = (t - t_last) / 2; none at the ``first`` sample), then
    ``times[i] = t``, ``drift[i] = v - integral``, ``used_rows[i] = used``, and ``a`` kept
    as ``a_last``, in one call that rounds as the numpy expressions."""
    for j in range(v.shape[0]):
        if not first:
            integral[j] += half_dt * (a[j] + a_last[j])
        drift[i, j] = v[j] - integral[j]
        used_rows[i, j] = used[j]
        a_last[j] = a[j]
    times[i] = t


def warm_up() -> None:
    """Load (the first time on a machine: compile) the window fit and the sample's
    ring-buffer write (the estimate in use: a writable or a read-only vector)."""
    t = np.array([0.0, 1e-3, 2e-3, -np.inf])
    drift, used = np.zeros((4, 2)), np.zeros((4, 2))
    _window_fit(t, drift, used, -1.0)
    x, locked = np.zeros(2), np.zeros(2)
    locked.setflags(write=False)
    for estimate in (x, locked):
        _record(0.5, False, 0.0, x, np.zeros(2), x, estimate, np.zeros(2), t, drift, used, 0)


register_warm_up(__name__, warm_up)
