"""Flexible links as chains of rigid bars and passive springs: the lumped-beam recipe.

A uniform Euler-Bernoulli beam (bending stiffness EI [N m^2], length L [m], mass per
metre rho_A [kg/m]) clamped to a motor is cut into n segments of length l = L / n. Each
segment's bending compliance is lumped into one rotational spring at the segment's
centre, of stiffness

    k = EI / l                [N m/rad]

(a segment under a bending moment M turns its end by M l / EI), and the beam between two
springs is a rigid bar carrying the beam's own mass and rotary inertia: bars of length
l / 2, l, ..., l, l / 2 (n + 1 bars, the first clamped to the motor), each of mass
rho_A l_bar and centroidal inertia rho_A l_bar^3 / 12. This is the finite-segment
(Hencky bar-chain) form of the lumped-parameter model, with the springs at the segment
centres rather than at their roots: the springs then sample the beam's curvature at the
midpoints of equal intervals, so the static tip deflection under a tip load is
F L^3 / (3 EI) (1 - 1 / (4 n^2)), second order in 1 / n, where springs at the segment
roots overestimate it to first order, (1 + 3 / (2 n) + ...). The first natural frequency
of the clamped chain (motor held) converges to the cantilever's

    omega_1 = (beta_1 L)^2 sqrt(EI / (rho_A L^4)),   beta_1 L = 1.8751 (cos x cosh x = -1)

as n grows (``tests/test_flexible_arm.py`` checks it).

Damping is stiffness proportional: every spring has a damper c = beta k, so a mode of the
undamped chain (motors held) of frequency omega_i has the damping ratio
zeta_i = beta omega_i / 2 (the chain's damping matrix is beta times its stiffness matrix:
Rayleigh damping without the mass term); the high modes of a fine lumping are strongly
damped, as the material damping of real beams makes them.

Two such beams, each driven at its root by a motor, make :data:`FLEXIBLE_ARM`: motor A1
at the base, beam 1 lumped with three springs (A2-A4), motor A5 at mid-span, beam 2 with
three springs (A6-A8); the two half bars on either side of the mid motor meet there. The
file ``robots/flexible_arm.urdf`` is
:func:`~predictive_control.model.planar_chain.planar_chain_urdf` of it
(``robots/flexible_arm.md``: the parameter table and how to regenerate it).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

from ..checks import integer, non_negative, positive
from .planar_chain import PlanarChainSpec

CANTILEVER_ROOT = 1.8751040687119611
"""beta_1 L of a clamped-free Euler-Bernoulli beam: the smallest root of
cos x cosh x = -1."""


@dataclass(frozen=True)
class Beam:
    """A uniform Euler-Bernoulli beam with stiffness-proportional damping.

    Attributes:
        bending_stiffness_Nm2: EI [N m^2].
        length_m: L [m].
        mass_per_length_kg_m: rho_A [kg/m].
        damping_time_s: beta [s]: each lumped spring k gets the damper c = beta k.
    """

    bending_stiffness_Nm2: float
    length_m: float
    mass_per_length_kg_m: float
    damping_time_s: float = 0.0

    def __post_init__(self) -> None:
        positive("bending_stiffness_Nm2", self.bending_stiffness_Nm2, "N m^2")
        positive("length_m", self.length_m, "m")
        positive("mass_per_length_kg_m", self.mass_per_length_kg_m, "kg/m")
        non_negative("damping_time_s", self.damping_time_s, "s")

    @property
    def mass_kg(self) -> float:
        """rho_A L [kg]."""
        return self.mass_per_length_kg_m * self.length_m

    def cantilever_frequency(self, length_m: float | None = None) -> float:
        """First natural frequency of the beam clamped at one end, free at the other,
        omega_1 = (beta_1 L)^2 sqrt(EI / (rho_A L^4)) [rad/s].

        Args:
            length_m: Another length of the same section [m] (e.g. two beams end to end
                with the motor between them held); default L.
        """
        L = self.length_m if length_m is None else length_m
        ei, rho = self.bending_stiffness_Nm2, self.mass_per_length_kg_m
        return CANTILEVER_ROOT**2 * math.sqrt(ei / (rho * L**4))

    def spring(self, n_springs: int) -> tuple[float, float]:
        """(k [N m/rad], c [N m s/rad]) of each of ``n_springs`` lumped springs:
        k = EI / l with l = L / n, c = beta k."""
        n = integer("n_springs", n_springs, minimum=1)
        k = self.bending_stiffness_Nm2 * n / self.length_m
        return k, self.damping_time_s * k

    def bars(self, n_springs: int) -> list[float]:
        """Lengths of the n + 1 rigid bars between the clamp, the springs and the free
        end [m]: l / 2, l, ..., l, l / 2 with l = L / n."""
        n = integer("n_springs", n_springs, minimum=1)
        segment = self.length_m / n
        return [segment / 2, *([segment] * (n - 1)), segment / 2]


def lumped_chain(
    name: str, beams: Sequence[tuple[Beam, int]], tip_mass_kg: float = 0.0
) -> PlanarChainSpec:
    """A planar chain of beams, each driven at its root by a motor and lumped into
    rigid bars and passive springs (module docstring).

    The first bar of each beam turns with its motor; the last bar of one beam and the
    first of the next are joined by the next beam's motor.

    Args:
        name: Robot name.
        beams: (beam, number of springs n) from the base outwards.
        tip_mass_kg: A point mass at the free end [kg] (0: the bare beam).

    Returns:
        The chain's spec: joints A1, A2, ... in order, the motors at each beam's root,
        the springs passive with (k, c) of :meth:`Beam.spring`.
    """
    if not beams:
        raise ValueError("a lumped chain needs at least one beam")
    lengths: list[float] = []
    masses: list[float] = []
    passive: dict[int, tuple[float, float]] = {}
    for beam, n in beams:
        spring = beam.spring(n)
        for i, bar in enumerate(beam.bars(n)):
            if i > 0:  # the bar after a spring; the first bar is the motor's
                passive[len(lengths)] = spring
            lengths.append(bar)
            masses.append(beam.mass_per_length_kg_m * bar)
    inertias = [m * length**2 / 12.0 for m, length in zip(masses, lengths)]
    return PlanarChainSpec(
        name=name,
        masses=masses,
        inertias=inertias,
        lengths=lengths,
        tip_mass=tip_mass_kg,
        passive=passive,
    )


FLEXIBLE_BEAM = Beam(
    bending_stiffness_Nm2=20.0,
    length_m=0.3,
    mass_per_length_kg_m=2.5,
    damping_time_s=2.5e-3,
)
"""Each beam of the bundled flexible arm: EI = 20 N m^2, L = 0.3 m, rho_A = 2.5 kg/m,
beta = 2.5 ms. With three springs (l = 0.1 m): k = 200 N m/rad, c = 0.5 N m s/rad, bars of
0.25 kg, 2.1e-4 kg m^2 (the issue's chain of 10 cm links)."""

FLEXIBLE_SPRINGS_PER_BEAM = 3
"""Springs per beam of the bundled flexible arm (2 motors + 6 passive joints)."""

FLEXIBLE_ARM = lumped_chain(
    "flexible_arm",
    [(FLEXIBLE_BEAM, FLEXIBLE_SPRINGS_PER_BEAM), (FLEXIBLE_BEAM, FLEXIBLE_SPRINGS_PER_BEAM)],
)
"""The bundled flexible-link arm (``robots/flexible_arm.urdf``): two motors (A1 at the
base, A5 at mid-span) and six passive springs."""


__all__ = [
    "CANTILEVER_ROOT",
    "FLEXIBLE_ARM",
    "FLEXIBLE_BEAM",
    "FLEXIBLE_SPRINGS_PER_BEAM",
    "Beam",
    "lumped_chain",
]
