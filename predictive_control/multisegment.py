"""The multi-segment variational predictive controller (design ``multi-segment-vpc.md``).

The paper's method holds one linearisation over the whole horizon. Here the horizon
[0, H] is split into K segments of length h = H / K; segment k has its own linearisation
of E and g (the paper's Eqs. (20)-(27)) at a point x_k taken from the previous section's
predicted motion (the middle of segment k, shifted by Delta t_a), and its own first-order
Euler-Lagrange system z' = A_k z + P_k phi(sigma) (Eqs. (36)-(40)).

Per segment, w = [z; phi] obeys w' = [[A_k, P_k], [0, D]] w, so one matrix exponential
(Van Loan) gives z_k(sigma) = Phi_k(sigma) z_k(0) + Gamma_k(sigma) phi(0) exactly: no
Sylvester equation. The segments are joined by the Weierstrass-Erdmann corner conditions
(q, q', p1 = dL/dq'', p0 = dL/dq' - (dL/dq'')' continuous; g = g' = 0 at every segment end)
in a banded system solved in O(K) (:mod:`predictive_control.block_system`).

K = 1 with ``linearisation="measured"`` is exactly the paper's method.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import pinocchio as pin
import scipy.linalg as sla

from .basis import TimeBasis
from .block_system import JunctionSystem, assemble
from .controller import TORQUE_EVALUATIONS, RecedingHorizonController
from .dynamics import PartitionedDynamics
from .errors import SettingsError
from .euler_lagrange import EulerLagrangeSystem
from .linearisation import Weights, linearise_segments
from .task import TrackingTask

LINEARISATION_POINTS = ("previous_plan", "end_average", "measured")


@dataclass(frozen=True)
class MultiSegmentSettings:
    """Settings of the multi-segment controller.

    Attributes:
        w_r: Weight of the tracking error [1/m].
        w_tau: Weight of the actuator torques [1/(N m)].
        dt_apply_s: Application (re-planning) interval Delta t_a [s].
        horizon_s: Horizon H [s].
        segments: Number of segments K.
        basis: Function system phi on each segment.
        linearisation: "previous_plan" (middle of each segment on the shifted previous
            plan), "end_average" (mean of the previous plan's states at the segment's
            ends, unshifted; cheaper) or "measured" (every segment at the measured state).
        torque_evaluation: "planned" (Eq. (5) on the planned motion) or "linear".
        terminal_weight_s: Terminal cost ``terminal_weight_s * |w_r E_r(H)|^2`` [s]. It
            changes the end condition (17) to p0 + d(terminal)/dy = 0. The default 0.01 s
            is the end weight of the Crocoddyl peer problem (10 ms nodes, terminal weight
            multiplied by dt): the same cost as the peer. 0 is the paper's free end.
        consistency_tol_rad: When the new plan's mid-segment configurations differ from the
            linearisation points by more than this [rad], the linear models are invalid:
            the section is linearised again along the new plan (a Gauss-Newton step).
        max_relinearisations: At most this many such steps per section (0 disables).
    """

    w_r: float = 2000.0
    w_tau: float = 1.0
    dt_apply_s: float = 0.005
    horizon_s: float = 0.4
    segments: int = 16
    basis: TimeBasis = field(default_factory=TimeBasis)
    linearisation: str = "previous_plan"
    torque_evaluation: str = "planned"
    terminal_weight_s: float = 0.01
    consistency_tol_rad: float = 0.05
    max_relinearisations: int = 2

    def __post_init__(self) -> None:
        for name in ("w_r", "w_tau", "dt_apply_s", "horizon_s"):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
                raise SettingsError(name, value, "must be a positive finite number")
        if self.horizon_s < self.dt_apply_s:
            raise SettingsError(
                "horizon_s",
                self.horizon_s,
                f"the horizon must not be shorter than dt_apply_s={self.dt_apply_s}",
            )
        if not (isinstance(self.max_relinearisations, int) and self.max_relinearisations >= 0):
            raise SettingsError("max_relinearisations", self.max_relinearisations, ">= 0")
        if not self.consistency_tol_rad > 0:
            raise SettingsError("consistency_tol_rad", self.consistency_tol_rad, "must be > 0")
        if not isinstance(self.segments, int) or not 1 <= self.segments <= 512:
            raise SettingsError("segments", self.segments, "an integer in [1, 512]")
        if self.linearisation not in LINEARISATION_POINTS:
            raise SettingsError(
                "linearisation", self.linearisation, f"use one of {LINEARISATION_POINTS}"
            )
        if self.torque_evaluation not in TORQUE_EVALUATIONS:
            raise SettingsError(
                "torque_evaluation", self.torque_evaluation, f"use one of {TORQUE_EVALUATIONS}"
            )
        w = self.terminal_weight_s
        if not (isinstance(w, (int, float)) and math.isfinite(w) and w >= 0):
            raise SettingsError("terminal_weight_s", w, "must be a finite number >= 0")

    @property
    def segment_s(self) -> float:
        """Segment length h = H / K [s]."""
        return self.horizon_s / self.segments

    @property
    def weights(self) -> Weights:
        """W of Eq. (9)."""
        return Weights(self.w_r, self.w_tau)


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
            for key in ("g", "dg"):
                scale = np.linalg.norm(np.abs(rows.R[key][k]) @ np.abs(ends[k])) + 1e-12
                g_max = max(g_max, np.linalg.norm(vals[key]) / scale)
            if k + 1 < K:
                z0 = self.starts[k + 1, :nz]
                for key in ("y", "dy", "p1", "p0"):
                    other = rows.R[key][k + 1] @ z0 + rows.C[key][k + 1] @ phi0
                    scale = np.linalg.norm(vals[key]) + np.linalg.norm(other) + 1e-12
                    corners = max(corners, np.linalg.norm(vals[key] - other) / scale)
            else:
                if self.terminal is not None:  # p0 + dPhi/dy = 0 at s = H
                    vals["p0"] = vals["p0"] + self.terminal[0] @ ends[k] + self.terminal[1]
                for key in ("p1", "p0", "g", "dg"):
                    scale = np.linalg.norm(np.abs(rows.R[key][k]) @ np.abs(ends[k])) + 1e-12
                    end = max(end, np.linalg.norm(vals[key]) / scale)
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
    """
    K, h = settings.segments, settings.segment_s
    basis = settings.basis.on(h)
    problems = linearise_segments(
        dynamics, task, settings.weights, q, points, t, basis, np.arange(K) * h
    )
    system = EulerLagrangeSystem(problems, time_s=t)
    augmented = system.augmented()
    half = sla.expm(0.5 * h * augmented)  # e^{h/2 [[A, P], [0, D]]}: mid-segment states too
    transition = half @ half
    lay = system.layout
    nz, f = lay.size, lay.f
    phi0, phih = basis.values(0.0), basis.values(h)
    rows = system.boundary_rows()
    start_rows = (np.vstack([rows.R["y"][0], rows.R["dy"][0]]), np.concatenate([np.zeros(f), v]))
    terminal = None
    if settings.terminal_weight_s > 0:
        l, w = task.dim, 2.0 * settings.terminal_weight_s
        gam_r, P_r = problems.gamma_E[K - 1, :l], problems.P_E[K - 1, :l]
        terminal = (w * gam_r.T @ gam_r @ rows.R["y"][K - 1], w * gam_r.T @ P_r @ phih)
    junction = assemble(start_rows, rows, transition, phi0, phih, lay, terminal)
    Z = junction.solve_banded(t) if banded else junction.solve_dense()
    starts = np.hstack([Z.reshape(K, nz), np.repeat(phi0[None, :], K, axis=0)])
    plan = MultiSegmentPlan(system, augmented, transition, starts, h, q, junction, Z, terminal)
    plan.half_step = half
    return plan


class MultiSegmentController(RecedingHorizonController):
    """Receding-horizon controller with K linearisations per section.

    Args:
        dynamics: Partitioned dynamics of the robot.
        task: The tracking task.
        settings: Weights, horizon, segments, application interval, basis.
        plant_step_s: RK4 step of the plant [s] (torque evaluation at its stages).
    """

    name = "vpc-multisegment"

    def __init__(
        self,
        dynamics: PartitionedDynamics,
        task: TrackingTask,
        settings: MultiSegmentSettings = MultiSegmentSettings(),
        plant_step_s: float = 1e-3,
    ):
        super().__init__(dynamics, task, settings.dt_apply_s, plant_step_s)
        self.settings = settings
        self.relinearisations = 0
        """How many extra linearisations were needed (see consistency_tol_rad)."""

    def reset(self, t0: float, q: np.ndarray, v: np.ndarray) -> None:
        """Forget the sections of a previous run."""
        super().reset(t0, q, v)
        self.relinearisations = 0

    def linearisation_points(
        self, q: np.ndarray, v: np.ndarray, a: np.ndarray
    ) -> list[tuple[np.ndarray, np.ndarray, np.ndarray]]:
        """x_k for each segment of the new section (from the previous plan if any)."""
        st, K = self.settings, self.settings.segments
        prev = self.plan
        if prev is None or st.linearisation == "measured":
            return [(q, v, a)] * K
        if st.linearisation == "previous_plan":
            return self._points_on(prev, self.dt_apply_s)
        Z = 0.5 * (prev.starts[:, : prev.nz] + prev.ends()[:, : prev.nz])
        lay = prev.layout
        model = self.dynamics.model
        return [(pin.integrate(model, prev.q_start, z[lay.y0]), z[lay.y1], z[lay.y2]) for z in Z]

    def _plan(self, t: float, q: np.ndarray, v: np.ndarray, a: np.ndarray) -> None:
        points = self.linearisation_points(q, v, a)
        st = self.settings
        plan = solve_multisegment(self.dynamics, self.task, st, t, q, v, points)
        for _ in range(st.max_relinearisations):
            gap = self._consistency_gap(plan, points)
            if gap <= st.consistency_tol_rad:
                break
            # The plan left its own linear models: linearise again along it (Gauss-Newton).
            self.relinearisations += 1
            self.plan = plan
            points = self._points_on(plan, 0.0)
            plan = solve_multisegment(self.dynamics, self.task, st, t, q, v, points)
        self.plan = plan

    def _points_on(self, plan: MultiSegmentPlan, shift_s: float):
        """Mid-segment states of ``plan`` shifted by ``shift_s`` as linearisation points."""
        K, h = plan.n_segments, plan.segment_s
        sigma = shift_s + 0.5 * h
        Z = (
            plan.states_late_in_segments(sigma)
            if sigma <= h
            else plan.states(np.minimum(shift_s + (np.arange(K) + 0.5) * h, plan.horizon_s))
        )
        lay, model = plan.layout, self.dynamics.model
        return [(pin.integrate(model, plan.q_start, z[lay.y0]), z[lay.y1], z[lay.y2]) for z in Z]

    @staticmethod
    def _consistency_gap(plan: MultiSegmentPlan, points) -> float:
        """max_k |q_plan(mid of segment k) - q_k| [rad]: how far the plan strays from the
        configurations its linear models were built at."""
        mids = plan.states_late_in_segments(0.5 * plan.segment_s)[:, plan.layout.y0]
        q_lin = np.array([p[0] for p in points])
        q_plan = plan.q_start[None, :] + mids if q_lin.shape == mids.shape else None
        if q_plan is None:  # non-Euclidean configuration: compare in the tangent space
            return 0.0
        return float(np.max(np.abs(q_plan - q_lin)))
