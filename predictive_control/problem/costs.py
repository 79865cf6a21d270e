r"""The terms of the section cost: each one a block of rows of the error vector E.

The section cost is ``int |E|^2 ds`` (paper Eq. (11) with E of Eq. (8)); every term is a
block of rows of E, and every row is linearised in the same affine form

    E_rows ~ alpha y'' + beta y' + gamma y + c,        c = const + (fitted r_d) phi,

around each segment's linearisation point (Eqs. (20)-(26)). A term is written once, here,
as a compiled function that fills its rows of (alpha, beta, gamma, c); both section solvers
(the numpy reference and the compiled kernels) consume the stacked coefficients, so a new
term needs no change in either solver. The terms, in the order of their rows:

* **tracking** (l rows): ``w_r (r_d(t) - r(q))`` (Eq. (6));
* **effort** (m rows): ``w_tau H_a^+ T_a (M q'' + h)`` (Eq. (5)), or with
  ``static_effort`` the torque above that of static equilibrium,
  ``w_tau (tau - tau_s(q))`` with ``tau_s = H_a^+ T_a (g(q) - tau_passive(q, 0))``
  (the analogue of Crocoddyl's ``ResidualModelControlGrav``): holding the arm up against
  gravity or springs costs nothing, moving it does;
* **posture** (f rows): ``w_q,i (q - q_ref)_i`` (holds the null space of a redundant arm);
* **velocity** (f rows): ``w_v,i q'_i``;
* **torque limits** (m rows, penalty of an active set): ``w_lim (tau_j - tau_target,j)`` on
  the segments and joints whose planned torque would leave its box, with the target the
  box's edge (:mod:`~predictive_control.control.torque_limits`);
* **joint limits** (2 f rows, penalty of an active set): ``w_p,kj (q_j - q_target,kj)``
  and ``w_v,kj (q'_j - v_target,kj)`` on the segments k and coordinates j whose planned
  position or velocity would leave its range, with the targets the range's edges less a
  margin (:mod:`~predictive_control.control.joint_limits`). On a passive coordinate the
  rows act through the coupling of Eq. (3): the motors move the joint as far as they can.
* **trust region** (f rows, only in a trust-region step of the multi-segment controller):
  ``w_t (y - y_k)`` on segment k, with y_k its own linearisation point: it keeps the plan
  where its linear models hold (:mod:`~predictive_control.control.consistency`).

The constraint g of Eq. (3) is affine in the same way: ``T_u (M q'' + h)`` (Eq. (27)).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cached_property

import numpy as np

from ..compiled import jit
from ..errors import SettingsError


@dataclass(frozen=True)
class Weights:
    """The weights of the section cost (Eq. (9), extended by regularising terms).

    Attributes:
        w_r: Tracking error weight [1/m].
        w_tau: Actuator torque weight [1/(N m)].
        w_posture: Posture weight w_q [1/rad] on every joint (0: no posture rows).
        w_velocity: Joint-velocity weight w_v [s/rad] on every joint (0: none).
        static_effort: Penalise ``tau - tau_s(q)`` instead of tau.
        terminal_weight_s: Terminal cost ``terminal_weight_s * |w_r E_r(H)|^2`` [s].
    """

    w_r: float = 2000.0
    w_tau: float = 1.0
    w_posture: float = 0.0
    w_velocity: float = 0.0
    static_effort: bool = False
    terminal_weight_s: float = 0.0

    def __post_init__(self) -> None:
        for name in ("w_r", "w_tau"):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
                raise SettingsError(name, value, "must be a positive finite number")
        for name in ("w_posture", "w_velocity", "terminal_weight_s"):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value >= 0):
                raise SettingsError(name, value, "must be a finite number >= 0")


@dataclass(frozen=True, eq=False)
class SectionCost:
    """The cost terms of one robot's sections, resolved from :class:`Weights`.

    Attributes:
        weights: The scalar weights.
        posture_weights: w_q per DoF [1/rad], shape (f,); all zero: no posture rows.
        velocity_weights: w_v per DoF [s/rad], shape (f,); all zero: no velocity rows.
        posture_reference: q_ref [rad], shape (nq,), or None (then the posture rows are
            given their offset by the controller, see :meth:`posture_offset`).
        limit_weight: Penalty weight of an active torque limit [1/(N m)] (0: no limit rows).
        joint_limit_rows: Whether the joint-limit rows are present (their weights come
            per section and segment from the active set).
        trust_rows: Whether the trust-region rows are present (their weight comes per
            section).
    """

    weights: Weights
    posture_weights: np.ndarray
    velocity_weights: np.ndarray
    posture_reference: np.ndarray | None = None
    limit_weight: float = 0.0
    joint_limit_rows: bool = False
    trust_rows: bool = False

    def __post_init__(self) -> None:
        for array in (self.posture_weights, self.velocity_weights):
            array.setflags(write=False)

    @classmethod
    def uniform(
        cls,
        weights: Weights,
        nv: int,
        posture_reference: np.ndarray | None = None,
        limit_weight: float = 0.0,
    ) -> SectionCost:
        """The same posture and velocity weight on every DoF."""
        return cls(
            weights,
            np.full(nv, float(weights.w_posture)),
            np.full(nv, float(weights.w_velocity)),
            None if posture_reference is None else np.asarray(posture_reference, dtype=float),
            float(limit_weight),
        )

    @cached_property
    def has_posture(self) -> bool:
        """Whether the posture rows are present (asked every section: cached)."""
        return bool(np.any(self.posture_weights > 0))

    @cached_property
    def has_velocity(self) -> bool:
        """Whether the velocity rows are present (cached, as :attr:`has_posture`)."""
        return bool(np.any(self.velocity_weights > 0))

    @property
    def has_limits(self) -> bool:
        return self.limit_weight > 0

    def row_layout(self, l: int, m: int, f: int) -> dict[str, slice]:
        """Slices of E of each term, in row order (tracking, effort, posture, velocity,
        limits, joint_position, joint_velocity, trust); absent terms have no rows."""
        layout, start = {}, 0
        for name, size, present in (
            ("tracking", l, True),
            ("effort", m, True),
            ("posture", f, self.has_posture),
            ("velocity", f, self.has_velocity),
            ("limits", m, self.has_limits),
            ("joint_position", f, self.joint_limit_rows),
            ("joint_velocity", f, self.joint_limit_rows),
            ("trust", f, self.trust_rows),
        ):
            if present:
                layout[name] = slice(start, start + size)
                start += size
        return layout


# -- The terms (compiled; each fills its rows of one segment) --------------------------------
@jit
def affine_inverse_dynamics(Ms, Dv, Dq, ID, Y, V, Acc, const):
    """const = ID - D_q y - D_v q' - M q'': the constant of the linearised M q'' + h
    (Eqs. (20)-(21)) at one point; M symmetric (upper triangle read)."""
    f = ID.shape[0]
    for i in range(f):
        acc = ID[i]
        for j in range(f):
            acc -= Dq[i, j] * Y[j] + Dv[i, j] * V[j] + Ms[i, j] * Acc[j]
        const[i] = acc


@jit
def project_rows(T, scale, Ms, Dv, Dq, const, a_out, b_out, c_out, k_out):
    """Rows ``scale * T (M y'' + D_v y' + D_q y + const)``: the effort rows (T = H_a^+ T_a,
    Eq. (5)), the constraint rows (T = T_u, Eq. (3)) and the torque-limit rows."""
    f = Ms.shape[0]
    for r in range(T.shape[0]):
        row = T[r]
        off = 0.0
        for j in range(f):
            a, b, g = 0.0, 0.0, 0.0
            for e in range(f):
                a += row[e] * Ms[e, j]
                b += row[e] * Dv[e, j]
                g += row[e] * Dq[e, j]
            a_out[r, j], b_out[r, j], c_out[r, j] = scale * a, scale * b, scale * g
            off += row[j] * const[j]
        k_out[r] = scale * off


@jit
def tracking_rows(w_r, R, J, Y, c_out, k_out):
    """``w_r (r_d - r(q))`` linearised: gamma = -w_r J, const = -w_r (r - J y) (Eq. (20));
    the reference w_r r_d(t) enters through the fitted terms."""
    l, f = J.shape
    for i in range(l):
        off = R[i]
        for j in range(f):
            c_out[i, j] = -w_r * J[i, j]
            off -= J[i, j] * Y[j]
        k_out[i] = -w_r * off


@jit
def posture_rows(weights, offset, c_out, k_out):
    """``w_q,i (y_i + offset_i)`` with offset = q_s (-) q_ref (tangent space)."""
    for i in range(weights.shape[0]):
        c_out[i, i] = weights[i]
        k_out[i] = weights[i] * offset[i]


@jit
def velocity_rows(weights, b_out):
    """``w_v,i y'_i``."""
    for i in range(weights.shape[0]):
        b_out[i, i] = weights[i]


@jit
def add_joint_limit_rows(b_E, c_E, P_E, E_const, i_pos, i_vel, ones, position_w,
                         position_offset, velocity_w, velocity_target):  # fmt: skip
    """The joint-limit rows of every segment, written into a section's coefficients
    (K, nE, ...): ``w_p,ki (y_i + offset_ki)`` with offset = q_s,i - q_target,ki (rows
    from ``i_pos``; y is the deviation from the section start q_s) and
    ``w_v,ki (y'_i - v_target,ki)`` (rows from ``i_vel``), their constants fitted on the
    basis through ``ones`` (the coefficients of the constant 1, (n,)); weight 0: an
    inactive (zero) row."""
    K, f = position_w.shape
    n = ones.shape[0]
    for k in range(K):
        for i in range(f):
            rp, rv = i_pos + i, i_vel + i
            c_E[k, rp, i] = position_w[k, i]
            E_const[k, rp] = position_w[k, i] * position_offset[k, i]
            b_E[k, rv, i] = velocity_w[k, i]
            E_const[k, rv] = -velocity_w[k, i] * velocity_target[k, i]
            for c in range(n):
                P_E[k, rp, c] = E_const[k, rp] * ones[c]
                P_E[k, rv, c] = E_const[k, rv] * ones[c]


@jit
def add_trust_rows(c_E, P_E, E_const, i_row, ones, weight, Y):
    """The trust-region rows ``w_t (y_i - y_k,i)`` of every segment k, written into a
    section's coefficients (K, nE, ...), y_k = Y[k] the segment's linearisation point
    (deviation from the section start), their constants fitted through ``ones``."""
    K, f = Y.shape
    n = ones.shape[0]
    for k in range(K):
        for i in range(f):
            r = i_row + i
            c_E[k, r, i] = weight
            E_const[k, r] = -weight * Y[k, i]
            for c in range(n):
                P_E[k, r, c] = E_const[k, r] * ones[c]


__all__ = ["SectionCost", "Weights"]
