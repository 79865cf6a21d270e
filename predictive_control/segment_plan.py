"""The plan of one multi-segment section: K linked segment solutions (design doc).

:func:`solve_multisegment` linearises every segment (batched), forms each segment's
Euler-Lagrange system, propagates it with one augmented matrix exponential (Van Loan) and
solves the junction system (:mod:`predictive_control.block_system`); the resulting
:class:`MultiSegmentPlan` evaluates the optimal motion anywhere in the section and checks
its own residuals.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np
import scipy.linalg as sla

from .block_system import JunctionSystem, assemble
from .dynamics import PartitionedDynamics
from .euler_lagrange import EulerLagrangeSystem
from .linearisation import linearise_segments
from .task import TrackingTask
from .torque_rate import TorqueRateSystem

if TYPE_CHECKING:
    from .multisegment import MultiSegmentSettings


class MultiSegmentPlan:
    """The optimal motion of one section, K segments; evaluate at any s in [0, H].

    Attributes:
        system: Euler-Lagrange systems of all segments (arrays with a leading axis K).
        augmented: [[A_k, P_k], [0, D]] per segment, shape (K, nz + n, nz + n).
        transition: e^{h [[A_k, P_k], [0, D]]} per segment, same shape.
        starts: Augmented start states w_k(0) = [z_k(0); phi(0)], shape (K, nz + n).
        segment_s: Segment length h [s].
        q_start: Configuration y is measured from (section start), shape (nq,).
        junction: The solved junction system (for residual checks).
        solution: Its solution Z, shape (K nz,).
        terminal: (R_t, c_t) of the terminal cost's gradient in the end condition, or None.
    """

    def __init__(
        self,
        system: EulerLagrangeSystem,
        augmented: np.ndarray,
        transition: np.ndarray,
        starts: np.ndarray,
        segment_s: float,
        q_start: np.ndarray,
        junction: JunctionSystem,
        solution: np.ndarray,
        terminal: tuple[np.ndarray, np.ndarray] | None = None,
    ):
        self.system = system
        self.terminal = terminal
        self.augmented = augmented
        self.transition = transition
        self.starts = starts
        self.segment_s = segment_s
        self.q_start = q_start
        self.junction = junction
        self.solution = solution
        self.nz = system.layout.size
        self._step_cache: dict[float, tuple[np.ndarray, list[np.ndarray]]] = {}
        self.half_step: np.ndarray | None = None
        """e^{h/2 [[A_k, P_k], [0, D]]} per segment, when the solver computed it."""

    @property
    def layout(self):
        """Index slices of z."""
        return self.system.layout

    @property
    def n_segments(self) -> int:
        """K."""
        return self.starts.shape[0]

    @property
    def horizon_s(self) -> float:
        """H [s]."""
        return self.segment_s * self.n_segments

    def locate(self, s: float) -> tuple[int, float]:
        """Segment index and local time of section time s."""
        k = min(max(int(s // self.segment_s), 0), self.n_segments - 1)
        return k, s - k * self.segment_s

    def ends(self) -> np.ndarray:
        """Augmented states at the segment ends w_k(h), shape (K, nz + n)."""
        return np.einsum("kij,kj->ki", self.transition, self.starts)

    def states_late_in_segments(self, sigma: float) -> np.ndarray:
        """z_k(sigma) of every segment for one local time sigma in [h/2, h].

        Cubic Hermite interpolation between the mid and end states, with the exact
        derivatives w' = [[A_k, P_k], [0, D]] w at both: no exponential; the error is
        O((h/2)^4 |z''''|), far below the linearisation's own. Used for the next
        section's linearisation points.
        """
        h = self.segment_s
        if self.half_step is None or not (0.5 * h <= sigma <= h):
            k = np.arange(self.n_segments)
            return self.states(k * h + sigma)
        w0 = np.einsum("kij,kj->ki", self.half_step, self.starts)
        w1 = self.ends()
        m0 = np.einsum("kij,kj->ki", self.augmented, w0)
        m1 = np.einsum("kij,kj->ki", self.augmented, w1)
        d = 0.5 * h
        x = (sigma - d) / d
        h00, h10 = 2 * x**3 - 3 * x**2 + 1, x**3 - 2 * x**2 + x
        h01, h11 = -2 * x**3 + 3 * x**2, x**3 - x**2
        w = h00 * w0 + h10 * d * m0 + h01 * w1 + h11 * d * m1
        return w[:, : self.nz]

    def state(self, s: float) -> np.ndarray:
        """z(s) (one matrix exponential)."""
        k, sigma = self.locate(s)
        return (sla.expm(sigma * self.augmented[k]) @ self.starts[k])[: self.nz]

    def states(self, s: np.ndarray) -> np.ndarray:
        """z at several section times (one batched exponential), shape (N, nz)."""
        s = np.asarray(s, dtype=float)
        loc = [self.locate(x) for x in s]
        ks = np.array([k for k, _ in loc])
        sig = np.array([x for _, x in loc])
        E = sla.expm(sig[:, None, None] * self.augmented[ks])
        return np.einsum("nij,nj->ni", E, self.starts[ks])[:, : self.nz]

    def state_near_start(self, s: float, step: float) -> np.ndarray:
        """z(s) for s = j * step inside segment 0 by cached propagation (plant path)."""
        j = s / step
        jr = round(j)
        if abs(j - jr) > 1e-6 or jr < 0 or (jr * step) > self.segment_s + 1e-12:
            return self.state(s)
        cached = self._step_cache.get(step)
        if cached is None:
            cached = (sla.expm(step * self.augmented[0]), [self.starts[0]])
            self._step_cache[step] = cached
        M, powers = cached
        while len(powers) <= jr:
            powers.append(M @ powers[-1])
        return powers[jr][: self.nz]

    def motion(self, s: float, step: float | None = None) -> tuple[np.ndarray, ...]:
        """(y, y', y'') of the planned motion at section time s."""
        z = self.state(s) if step is None else self.state_near_start(s, step)
        lay = self.layout
        return z[lay.y0], z[lay.y1], z[lay.y2]

    @property
    def torque_rows(self) -> slice:
        """Rows of E holding w_tau * tau."""
        return self.system.problem.torque_rows

    def error_vector(self, s: float, z: np.ndarray) -> np.ndarray:
        """E (Eq. (26)) of the segment holding s, at state z."""
        k, sigma = self.locate(s)
        pb, lay = self.system.problem, self.layout
        phi = pb.basis.values(sigma)
        return (
            pb.alpha_E[k] @ z[lay.y2]
            + pb.beta_E[k] @ z[lay.y1]
            + pb.gamma_E[k] @ z[lay.y0]
            + pb.P_E[k] @ phi
        )

    def residuals(self) -> dict[str, float]:
        """Relative residuals of the junction system, the segment ODEs and the corners.

        Returns:
            ``system``: |A Z - b| / |b| of the banded solve; ``ode``: max relative
            residual of z' = A_k z + P_k phi at interior points (central differences);
            ``corners``: max jump of (y, y', p1, p0) at junctions relative to their size;
            ``end``: max of |p1|, |p0|, |g|, |g'| at s = H relative to the terms' size;
            ``constraint``: max |g|, |g'| at segment ends relative to their terms.
        """
        J = self.junction
        res_sys = np.linalg.norm(J.A @ self.solution - J.b) / max(np.linalg.norm(J.b), 1e-300)
        h, nz, K = self.segment_s, self.nz, self.n_segments
        basis = self.system.problem.basis
        ode = 0.0
        for k in range(K):
            for sigma in (0.3 * h, 0.7 * h):
                s = k * h + sigma
                eps = 1e-4 * h
                z = self.state(s)
                dz = (self.state(s + eps) - self.state(s - eps)) / (2 * eps)
                rhs = self.system.A_fof[k] @ z + self.system.P_fof[k] @ basis.values(sigma)
                ode = max(ode, np.linalg.norm(dz - rhs) / max(np.linalg.norm(rhs), 1e-12))
        rows = self.system.boundary_rows()
        ends = self.ends()[:, :nz]
        phi0, phih = basis.values(0.0), basis.values(h)
        corners, end, g_max = 0.0, 0.0, 0.0
        for k in range(K):
            vals = {key: rows.R[key][k] @ ends[k] + rows.C[key][k] @ phih for key in rows.R}
            for key in self.system.end_keys:
                scale = np.linalg.norm(np.abs(rows.R[key][k]) @ np.abs(ends[k])) + 1e-12
                g_max = max(g_max, np.linalg.norm(vals[key]) / scale)
            if k + 1 < K:
                z0 = self.starts[k + 1, :nz]
                for key in self.system.continuity_keys:
                    other = rows.R[key][k + 1] @ z0 + rows.C[key][k + 1] @ phi0
                    scale = np.linalg.norm(vals[key]) + np.linalg.norm(other) + 1e-12
                    corners = max(corners, np.linalg.norm(vals[key] - other) / scale)
            else:
                if self.terminal is not None:  # p0 + dPhi/dy = 0 at s = H
                    vals["p0"] = vals["p0"] + self.terminal[0] @ ends[k] + self.terminal[1]
                # Relative to the largest term of the end conditions: a quantity that is
                # itself ~0 there (e.g. tau' under a rate penalty) has no scale of its own.
                keys = self.system.final_keys
                scale = max(
                    np.linalg.norm(np.abs(rows.R[key][k]) @ np.abs(ends[k])) for key in keys
                )
                for key in keys:
                    end = max(end, np.linalg.norm(vals[key]) / (scale + 1e-12))
        return {
            "system": float(res_sys),
            "ode": float(ode),
            "corners": float(corners),
            "end": float(end),
            "constraint": float(g_max),
        }


def solve_multisegment(
    dynamics: PartitionedDynamics,
    task: TrackingTask,
    settings: MultiSegmentSettings,
    t: float,
    q: np.ndarray,
    v: np.ndarray,
    points: list[tuple[np.ndarray, np.ndarray, np.ndarray]],
    banded: bool = True,
    tau_start: np.ndarray | None = None,
) -> MultiSegmentPlan:
    """Plan one section from the measured state with given linearisation points.

    Args:
        dynamics: Partitioned dynamics.
        task: Tracking task.
        settings: Controller settings.
        t: Section start time [s].
        q: Measured configuration (section start), shape (nq,).
        v: Measured velocity, shape (f,).
        points: Linearisation point (q_k, q'_k, q''_k) of each segment.
        banded: Solve by banded LU (default) or dense LU (reference for tests).
        tau_start: With a torque-rate penalty: the torque applied just before the section
            [N m], which the plan starts from (torque continuity); default zero.
    """
    K, h = settings.segments, settings.segment_s
    basis = settings.basis.on(h)
    problems = linearise_segments(
        dynamics, task, settings.weights, q, points, t, basis, np.arange(K) * h
    )
    if settings.w_torque_rate > 0:
        system = TorqueRateSystem(
            problems, dynamics.robot.H, settings.w_tau, settings.w_torque_rate, task.dim
        )
    else:
        system = EulerLagrangeSystem(problems, time_s=t)
    augmented = system.augmented()
    half = sla.expm(0.5 * h * augmented)  # e^{h/2 [[A, P], [0, D]]}: mid-segment states too
    transition = half @ half
    lay = system.layout
    nz, f = lay.size, lay.f
    phi0, phih = basis.values(0.0), basis.values(h)
    rows = system.boundary_rows()
    start_values = {"y": np.zeros(f), "dy": v}
    if "tau" in system.start_keys:
        start_values["tau"] = np.zeros(dynamics.n_inputs) if tau_start is None else tau_start
    start_rows = (
        np.vstack([rows.R[key][0] for key in system.start_keys]),
        np.concatenate([start_values[key] for key in system.start_keys]),
    )
    terminal = None
    if settings.terminal_weight_s > 0:
        l, w = task.dim, 2.0 * settings.terminal_weight_s
        gam_r, P_r = problems.gamma_E[K - 1, :l], problems.P_E[K - 1, :l]
        terminal = (w * gam_r.T @ gam_r @ rows.R["y"][K - 1], w * gam_r.T @ P_r @ phih)
    junction = assemble(start_rows, system, transition, phi0, phih, terminal)
    Z = junction.solve_banded(t) if banded else junction.solve_dense()
    starts = np.hstack([Z.reshape(K, nz), np.repeat(phi0[None, :], K, axis=0)])
    plan = MultiSegmentPlan(system, augmented, transition, starts, h, q, junction, Z, terminal)
    plan.half_step = half
    return plan
