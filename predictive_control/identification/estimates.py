"""What an identification found: estimates with intervals, the fit, what to trust.

:class:`IdentificationResult` holds the solution of
:func:`~predictive_control.identification.identify.identify` and gives it back in the
forms a user needs: a table (:meth:`~IdentificationResult.describe`), JSON
(:meth:`~IdentificationResult.summary`), :class:`PassiveJoint` values for ``track``
(:meth:`~IdentificationResult.passive_joints`), link inertias, the identified robot, and
the measured and predicted series of each equation for the fit plot
(:mod:`~predictive_control.identification.fit_series`). A rest position is derived from
(k, k q_rest) with its interval by the delta method.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np
import pinocchio as pin

from ..model.passive_joints import PassiveJoint
from ..model.physical_parameters import with_parameters
from ..model.robot import Robot
from .differentiation import FilteredMotion, Routes, SmoothingDifferentiator
from .estimation import CONDITION_WARNING, Z_95, Excitation, Fit
from .fit_series import FitSeries, fit_quality, fit_series
from .records import MotionRecord
from .regressor import INERTIAL_NAMES, Regressor

ROUNDOFF_INERTIA = 1e-9
"""A principal moment about the centre of mass below 0 by less than this times the trace of
the inertia about the joint's origin is roundoff (a point mass computed as a difference)."""
POOR_RELATIVE_CI = 0.1
"""A stiffness, damping or mass whose 95 % interval is wider than 10 % of it is poorly
determined (a warning says so)."""


@dataclass(frozen=True)
class NoiseReport:
    """The sensor noise estimated from the record (per DoF).

    Attributes:
        q: Standard deviation of the positions [rad or m], shape (f,).
        v: Of the velocities [rad/s], shape (f,).
        a: Of the recorded accelerations [rad/s^2], or None (differentiated).
    """

    q: np.ndarray
    v: np.ndarray
    a: np.ndarray | None


@dataclass(frozen=True)
class Estimate:
    """One identified parameter.

    Attributes:
        name: ``JOINT.stiffness``, ``JOINT.damping``, ``JOINT.rest_position``,
            ``LINK.mass``, ``LINK.m_cx`` (joint frame), ``LINK.com_x`` (link frame), ...
        unit: Its unit.
        nominal: The model's value.
        value: The estimate (nan where undetermined, e.g. the rest of a spring of k = 0).
        ci95: Half-width of its 95 % confidence interval (0 when held).
        bias: The estimated noise bias included in ``value`` (errors in variables).
        held: Why it was held at the file's value ("" when estimated).
    """

    name: str
    unit: str
    nominal: float
    value: float
    ci95: float
    bias: float
    held: str = ""


@dataclass(frozen=True, eq=False)
class IdentificationResult:
    """The solution of one identification (see the module docstring).

    Attributes:
        robot: The model identified against (nominal values).
        record: The record.
        regressor: The rows' builder (the unknowns).
        motion: The series at the rows of the fit (after L1 and L2).
        fit: The weighted least-squares solution.
        bias: The estimated noise bias of each unknown, shape (P,).
        excitation: What the motion excites.
        differentiator: The differentiation's smoother L1, or None when the record's q''
            was used.
        equation_filter: The equations' low-pass L2, or None.
        routes: Which reading q' and q'' came from, or None.
        noise: The sensor noise estimated from the record.
        smoothing_selection: How the smoothing was chosen.
        A, y: The rows, shapes (n, R, P) and (n, R).
    """

    robot: Robot
    record: MotionRecord
    regressor: Regressor
    motion: FilteredMotion
    fit: Fit
    bias: np.ndarray
    excitation: Excitation
    differentiator: SmoothingDifferentiator | None
    equation_filter: SmoothingDifferentiator | None
    routes: Routes | None
    noise: NoiseReport
    smoothing_selection: str
    A: np.ndarray
    y: np.ndarray

    # -- the parameters ---------------------------------------------------------------------
    @cached_property
    def x(self) -> np.ndarray:
        """The unknowns' values: the fit's, with an inertial parameter whose column is zero
        (the motion says nothing of it) set to the file's value scaled by the identified
        mass, so that the inertia stays the file's shape where it is not seen."""
        x = self.fit.x.copy()
        zero = {name for name, why in self.excitation.held if why == "its column is zero"}
        for owner, cols in self._inertial_columns().items():
            m_file = self.regressor.links[owner].inertia.mass
            if m_file > 0 and f"{owner}.m" not in zero:
                factor = x[cols[0]] / m_file
                for j in cols:
                    if self.regressor.unknowns[j].name in zero:
                        x[j] = self.regressor.unknowns[j].nominal * factor
        return x

    def _inertial_columns(self) -> dict[str, list[int]]:
        out: dict[str, list[int]] = {}
        for j, u in enumerate(self.regressor.unknowns):
            if u.kind == "inertial":
                out.setdefault(u.owner, []).append(j)
        return out

    @cached_property
    def estimates(self) -> tuple[Estimate, ...]:
        """Every identified parameter (springs: k, c, q_rest; links: mass, or the ten
        joint-frame parameters and the centre of mass in the link frame)."""
        x, cov, bias, ci = self.x, self.fit.cov, self.bias, self.fit.ci95
        held = dict(self.excitation.held)
        out: list[Estimate] = []
        unknowns = self.regressor.unknowns
        j = 0
        while j < len(unknowns):
            u = unknowns[j]
            if u.kind == "passive":
                joint = u.owner
                k, b = x[j], x[j + 2]
                k_unit, q_unit = u.unit, u.unit.split("/")[-1]
                out.append(Estimate(f"{joint}.stiffness", k_unit, u.nominal, k, ci[j], bias[j]))
                c = unknowns[j + 1]
                out.append(
                    Estimate(f"{joint}.damping", c.unit, c.nominal, x[j + 1], ci[j + 1],
                             bias[j + 1])
                )  # fmt: skip
                pj = {p.name: p for p in self.robot.passive_joints}[joint]
                if abs(k) > 1e-12:
                    grad = np.zeros(len(unknowns))
                    grad[j], grad[j + 2] = -b / k**2, 1.0 / k
                    rest_ci = Z_95 * float(np.sqrt(max(grad @ cov @ grad, 0.0)))
                    rest_bias = bias[j + 2] / k - b * bias[j] / k**2
                    rest = b / k
                else:
                    rest, rest_ci, rest_bias = float("nan"), float("nan"), 0.0
                out.append(
                    Estimate(f"{joint}.rest_position", q_unit, pj.rest_position, rest,
                             rest_ci, rest_bias)
                )  # fmt: skip
                j += 3
            elif u.kind == "mass":
                out.append(Estimate(u.name, u.unit, u.nominal, x[j], ci[j], bias[j]))
                j += 1
            else:
                cols = list(range(j, j + 10))
                for col in cols:
                    v = unknowns[col]
                    out.append(
                        Estimate(v.name, v.unit, v.nominal, x[col], ci[col], bias[col],
                                 held.get(v.name, ""))
                    )  # fmt: skip
                out += self._centre_of_mass(u.owner, cols)
                j += 10
        return tuple(out)

    def _centre_of_mass(self, link: str, cols: list[int]) -> list[Estimate]:
        """The link's centre of mass in its own frame, intervals by the delta method."""
        inertia = self.regressor.links[link]
        x, cov = self.x, self.fit.cov

        def com(p: np.ndarray) -> np.ndarray:
            return inertia.from_joint_frame(p).lever

        p0 = x[cols]
        c0 = com(p0)
        step = 1e-7 * max(float(np.abs(p0).max()), 1.0)
        J = np.column_stack([(com(p0 + step * e) - c0) / step for e in np.eye(10)])
        sub = cov[np.ix_(cols, cols)]
        ci = Z_95 * np.sqrt(np.clip(np.diag(J @ sub @ J.T), 0.0, None))
        nominal = inertia.inertia.lever
        return [
            Estimate(f"{link}.com_{axis}", "m", float(nominal[i]), float(c0[i]), float(ci[i]), 0.0)
            for i, axis in enumerate("xyz")
        ]

    def estimate(self, name: str) -> Estimate:
        """The estimate called ``name`` (e.g. ``A3.stiffness``, ``tip.mass``).

        Raises:
            KeyError: No such estimate (the message lists them).
        """
        for e in self.estimates:
            if e.name == name:
                return e
        raise KeyError(f"no estimate {name!r}; estimates: {[e.name for e in self.estimates]}")

    # -- back into the model ----------------------------------------------------------------
    def passive_joints(self) -> list[PassiveJoint]:
        """The identified passive joints (stiffness and damping below 0 written as 0, with
        a warning in :attr:`warnings`; an undetermined rest position kept nominal)."""
        by_name = {pj.name: pj for pj in self.robot.passive_joints}
        source = f"identified from {self.record.source or 'a record'}"
        out = []
        for joint in self.regressor.parameters.passive:
            k = self.estimate(f"{joint}.stiffness").value
            c = self.estimate(f"{joint}.damping").value
            rest = self.estimate(f"{joint}.rest_position").value
            if not np.isfinite(rest):
                rest = by_name[joint].rest_position
            out.append(PassiveJoint(joint, max(k, 0.0), max(c, 0.0), float(rest), source))
        return out

    def link_inertias(self) -> dict[str, pin.Inertia]:
        """The identified links' inertias in their own frames (an inertia about the
        centre of mass with a negative principal moment clipped to 0, with a warning)."""
        out = {}
        for link, params in self.regressor.link_parameters(self.x).items():
            inertia = self.regressor.links[link].from_joint_frame(params)
            out[link] = _clipped(inertia)
        return out

    def identified_robot(self) -> Robot:
        """The model with the identified values (for ``track(robot, ...)``)."""
        return with_parameters(self.robot, self.passive_joints(), self.link_inertias())

    # -- what to trust ----------------------------------------------------------------------
    @cached_property
    def warnings(self) -> tuple[str, ...]:
        """What limits the result, one line each (unexcited, weak, biased, clipped)."""
        out: list[str] = []
        if "WARNING" in self.smoothing_selection:
            out.append("the noise bias is above its target: " + self.smoothing_selection)
        zero: dict[str, list[str]] = {}
        for name, why in self.excitation.held:
            if why == "its column is zero":
                owner, quantity = name.rsplit(".", 1)
                zero.setdefault(owner, []).append(quantity)
            else:
                out.append(f"{name} is not excited by the motion ({why}): held at the file's value")
        for owner, quantities in zero.items():
            out.append(
                f"{owner}: {', '.join(quantities)} are not excited by the motion (their columns "
                "are zero): kept at the file's values scaled with the identified mass"
            )
        if self.excitation.weak:
            out.append(
                f"the regressor is ill-conditioned (condition number "
                f"{self.excitation.condition:.3g} > {CONDITION_WARNING:g}): "
                f"{', '.join(self.excitation.weak)} are weakly excited, their intervals wide"
            )
        for e in self.estimates:
            quantity = e.name.rsplit(".", 1)[1]
            if e.held or quantity not in ("stiffness", "damping", "mass"):
                continue
            if e.value < 0 and quantity != "mass":
                out.append(f"{e.name} is identified negative ({e.value:.4g} {e.unit}): used as 0")
            if abs(e.value) > 0 and e.ci95 > POOR_RELATIVE_CI * abs(e.value):
                out.append(
                    f"{e.name} is poorly determined: {e.value:.4g} +- {e.ci95:.2g} {e.unit} "
                    "(95 %); a motion that moves it more would help"
                )
            if abs(e.bias) > max(0.5 * e.ci95, 2e-3 * abs(e.value)):
                out.append(
                    f"{e.name}: the sensor noise biases it by about {e.bias:+.3g} {e.unit} "
                    "(errors in variables; more smoothing or a better sensor reduces it)"
                )
        for link, params in self.regressor.link_parameters(self.x).items():
            inertia = self.regressor.links[link].from_joint_frame(params)
            low = float(np.linalg.eigvalsh(inertia.inertia).min())
            trace_about_joint = float(params[4] + params[6] + params[9])  # I_xx + I_yy + I_zz
            roundoff = ROUNDOFF_INERTIA * max(abs(trace_about_joint), 1e-12)
            if inertia.mass <= 0:
                out.append(f"{link}: identified mass {inertia.mass:.4g} kg is not positive")
            elif low < -roundoff:
                out.append(
                    f"{link}: the identified inertia about the centre of mass has a principal "
                    f"moment {low:.3g} kg m^2 < 0; clipped to 0"
                )
        return tuple(out)

    # -- the fit ----------------------------------------------------------------------------
    @cached_property
    def series(self) -> FitSeries:
        """Measured against predicted per equation (for the fit plot)."""
        return fit_series(self)

    def fit_quality(self) -> list[dict[str, float | str]]:
        """Per equation: the residual RMS [N m], the measured series' RMS and R^2."""
        return fit_quality(self.series)


def _clipped(inertia: pin.Inertia) -> pin.Inertia:
    """The inertia with negative principal moments about its centre of mass set to 0."""
    values, vectors = np.linalg.eigh(inertia.inertia)
    if values.min() >= 0:
        return inertia
    fixed = vectors @ np.diag(np.clip(values, 0.0, None)) @ vectors.T
    return pin.Inertia(max(inertia.mass, 0.0), inertia.lever, fixed)


__all__ = ["INERTIAL_NAMES", "Estimate", "FitSeries", "IdentificationResult", "NoiseReport"]
