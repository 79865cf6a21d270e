"""Smoothing and differentiation of a record: q, q' and q'' from noisy readings.

Identification is offline, so the filter may look ahead: a Gaussian smoother L of standard
deviation sigma (its kernel cut at +- 4 sigma), centred on the sample, is zero-phase and has
**no delay**. Every series of the equation of motion goes through the same L: q and the
torques directly, q' and q'' as L applied to central differences of the readings
(``L D x``, which is ``D L x``: the derivatives of the one smoothed series). Both sides of
M(q) q'' + h = H tau + tau_passive therefore see the same low-pass, a torque jump and the
acceleration it causes attenuated alike (a Savitzky-Golay filter, whose derivative kernels
have other responses than its smoother, left a bias of 0.3-1 % on a mass here). The
Gaussian has no side lobes, so the second difference's amplification of high-frequency
noise stops where the Gaussian cuts off. The first and last :attr:`edge` samples, where
the kernel does not fit, are not used.

**Noise.** A white noise of standard deviation sigma_x on a series comes out of the
filter's d-th derivative with standard deviation ``sigma_x * gain_d``, ``gain_d =
||h_d||_2`` [1/s^d] (h_d the kernel). The sensors' sigma_x are estimated from the record
itself (:func:`estimate_noise_std`: the third differences of a smooth series are its
noise), and q' and q'' are taken from whichever reading gives the less noise: q'' is
either the derivative of the measured q' or the second derivative of q (an encoder of 1e-4
rad at 1 kHz beats a velocity reading of 1e-2 rad/s over a few tens of samples).

**Bias (errors in variables).** Noise left in q, q' and q'' enters the regressor's columns,
and least squares then underestimates the parameters they multiply (attenuation).
:mod:`~predictive_control.identification.estimation` measures this bias by replaying the
estimated noise through the filter and the regressor; the smoothing is chosen long enough
for it to be small and short enough not to distort the motion
(:func:`~predictive_control.identification.identify.identify`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.signal import fftconvolve

from ..errors import RecordError, SettingsError

PASSBAND_TOL = 0.01
"""The passband is where the smoother's gain is within 1 % of 1."""
KERNEL_HALF_WIDTH_SIGMAS = 4.0
"""The Gaussian kernel is cut at +- 4 sigma (the weight left out is 6e-5 of the whole)."""
NOISE_DIFFERENCE_ORDER = 3
"""Noise estimate from the third differences: var(D^3 x) = 20 sigma^2 for white noise, and
a smooth signal sampled at 1 kHz contributes dt^3 x''' to it, ~1e-9 of x'''."""


@dataclass(frozen=True)
class SmoothingDifferentiator:
    """A zero-phase Gaussian smoother and its central-difference derivatives.

    Attributes:
        sigma_s: Standard deviation of the Gaussian [s].
        dt_s: Sampling step [s].
    """

    sigma_s: float
    dt_s: float

    def __post_init__(self) -> None:
        if not (self.dt_s > 0 and math.isfinite(self.dt_s)):
            raise SettingsError("dt_s", self.dt_s, "a positive sampling step")
        if not (math.isfinite(self.sigma_s) and self.sigma_s >= self.dt_s):
            raise SettingsError(
                "smoothing", self.sigma_s,
                f"a standard deviation of at least one sample ({self.dt_s:g} s)",
            )  # fmt: skip

    @property
    def half_width(self) -> int:
        """Samples on each side of the centre in the smoother's kernel."""
        return int(math.ceil(KERNEL_HALF_WIDTH_SIGMAS * self.sigma_s / self.dt_s - 1e-9))

    @property
    def delay_s(self) -> float:
        """The filter's delay [s]: 0, the kernel is centred on the sample (offline)."""
        return 0.0

    @property
    def edge(self) -> int:
        """Samples at each end of a record that the kernel does not cover (not used)."""
        return self.half_width + 1

    def kernel(self, deriv: int = 0) -> np.ndarray:
        """The kernel of L D^d (the smoother after the d-th central difference), centred,
        in ``np.convolve``'s order, shape (2 edge + 1,)."""
        k = np.arange(-self.half_width, self.half_width + 1)
        smoother = np.exp(-0.5 * (k * self.dt_s / self.sigma_s) ** 2)
        smoother /= smoother.sum()
        difference = {0: np.array([0.0, 1.0, 0.0]),
                      1: np.array([1.0, 0.0, -1.0]) / (2.0 * self.dt_s),
                      2: np.array([1.0, -2.0, 1.0]) / self.dt_s**2}[deriv]  # fmt: skip
        return np.convolve(smoother, difference)

    def apply(self, x: np.ndarray, deriv: int = 0) -> np.ndarray:
        """L D^d x (time on axis 0, any further axes), shape (N - 2 edge, ...): the samples
        the kernel covers."""
        x = np.asarray(x, dtype=float)
        h = self.kernel(deriv).reshape((-1,) + (1,) * (x.ndim - 1))
        return fftconvolve(x, h, mode="valid", axes=0)

    def noise_gain(self, deriv: int = 0) -> float:
        """``||h_d||_2`` [1/s^d]: white noise of std sigma leaves with std sigma * gain."""
        return float(np.linalg.norm(self.kernel(deriv)))

    def gain_frequency_hz(self, gain: float) -> float:
        """The frequency [Hz] where the smoother's gain has fallen to ``gain``
        (the Gaussian's exp(-(2 pi f sigma)^2 / 2))."""
        return math.sqrt(-2.0 * math.log(gain)) / (2.0 * math.pi * self.sigma_s)

    def describe(self) -> str:
        """One line: the smoother, its delay, its passband and noise gains."""
        f99 = self.gain_frequency_hz(1.0 - PASSBAND_TOL)
        f50 = self.gain_frequency_hz(0.5)
        return (
            f"Gaussian smoother, sigma {1e3 * self.sigma_s:.3g} ms (kernel +- "
            f"{1e3 * self.half_width * self.dt_s:.0f} ms), zero-phase (delay "
            f"{self.delay_s:g} s); gain 0.99 at {f99:.2f} Hz, "
            f"0.5 at {f50:.2f} Hz; noise gains {self.noise_gain(0):.3g}, "
            f"{self.noise_gain(1):.3g} 1/s, {self.noise_gain(2):.3g} 1/s^2"
        )


def estimate_noise_std(x: np.ndarray) -> np.ndarray:
    """The standard deviation of white noise on each column of ``x`` (time on axis 0).

    From the median absolute third difference (robust to the few samples where a signal
    is not smooth, e.g. a torque jump): for white noise D^3 x has std sqrt(20) sigma.
    """
    x = np.asarray(x, dtype=float)
    if x.shape[0] <= NOISE_DIFFERENCE_ORDER:
        return np.zeros(x.shape[1:])
    d = np.diff(x, n=NOISE_DIFFERENCE_ORDER, axis=0)
    mad = np.median(np.abs(d - np.median(d, axis=0)), axis=0)
    return mad / 0.6744897501960817 / math.sqrt(20.0)


@dataclass(frozen=True)
class Routes:
    """Which reading each derivative is taken from.

    Attributes:
        velocity: "v" (the measured q', smoothed) or "q" (the first derivative of q).
        acceleration: "v" (the first derivative of q') or "q" (the second of q).
    """

    velocity: str
    acceleration: str

    def describe(self) -> str:
        v = "smoothed q'" if self.velocity == "v" else "d/dt of q"
        a = "d/dt of q'" if self.acceleration == "v" else "d^2/dt^2 of q"
        return f"q' = {v}, q'' = {a}"


def choose_routes(
    filt: SmoothingDifferentiator, sigma_q: np.ndarray, sigma_v: np.ndarray
) -> Routes:
    """The readings that give q' and q'' the less noise (by the estimated sigmas and the
    filter's gains; the measured q' where they tie, e.g. without noise)."""
    q_noise = float(np.max(sigma_q, initial=0.0))
    v_noise = float(np.max(sigma_v, initial=0.0))
    velocity = "q" if q_noise * filt.noise_gain(1) < v_noise * filt.noise_gain(0) else "v"
    accel = "q" if q_noise * filt.noise_gain(2) < v_noise * filt.noise_gain(1) else "v"
    return Routes(velocity, accel)


@dataclass(frozen=True)
class FilteredMotion:
    """A record's series after the smoother, the edges cut (time on axis 0).

    Attributes:
        t, q, v, a, tau: As in the record, shapes (n, ...), n = N - 2 edge.
        index: The record's sample index of each row, shape (n,).
    """

    t: np.ndarray
    q: np.ndarray
    v: np.ndarray
    a: np.ndarray
    tau: np.ndarray
    index: np.ndarray


def filter_motion(
    t: np.ndarray,
    q: np.ndarray,
    v: np.ndarray,
    tau: np.ndarray,
    filt: SmoothingDifferentiator,
    routes: Routes,
) -> FilteredMotion:
    """Smooth q and tau, take q' and q'' by ``routes``, cut the edges.

    ``q`` must be Euclidean (one coordinate per DoF); the caller converts continuous joints.

    Raises:
        RecordError: The record is not longer than three kernels.
    """
    n = t.size
    if n < 6 * filt.edge:
        raise RecordError(
            f"{n} samples ({n * filt.dt_s:.3g} s) are fewer than three smoothing kernels "
            f"({6 * filt.edge} samples of {filt.dt_s:g} s)",
            hint="record a longer motion or pass a shorter --smoothing",
        )
    keep = slice(filt.edge, n - filt.edge)
    vel = filt.apply(v) if routes.velocity == "v" else filt.apply(q, 1)
    acc = filt.apply(v, 1) if routes.acceleration == "v" else filt.apply(q, 2)
    return FilteredMotion(
        t=t[keep], q=filt.apply(q), v=vel, a=acc, tau=filt.apply(tau),
        index=np.arange(n)[keep],
    )  # fmt: skip
