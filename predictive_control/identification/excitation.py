"""An excitation motion: multi-sine joint references tracked by a PD on the plant.

A tracking run moves the arm along one path, which may leave a spring's damping or a
payload's mass weakly excited. The excitation moves every motor-driven joint j about its
start q0_j by a sum of sines of distinct harmonics of a base frequency f0 (joint j takes
the harmonics k = j + 1, j + 1 + m, j + 1 + 2 m, ... so that no two joints share a
frequency and their columns in the regressor are uncorrelated), with Schroeder phases (a
low peak for the sum), amplitudes falling as 1/k, a smooth envelope that starts and ends
at rest, and a peak of ``amplitude_rad`` (less where a joint limit is nearer). The passive
joints are driven through the arm's coupling and gravity; a harmonic near a spring's
resonance would swing it far, so the references are scaled down until the swing the
linearised model predicts (:func:`passive_swing`) is at most ``passive_amplitude_rad``.

The :class:`ExcitationController` tracks the references with a PD on the motor-driven
joints whose gain matrices are the inertia the motors feel at q0 with the passive joints
free, ``M_s = M_aa - M_au M_uu^-1 M_ua``: ``K_p = M_s (2 pi f_c)^2``, ``K_d = 2 zeta M_s
2 pi f_c``, so that every mode of the loop has f_c and zeta (gains from the diagonal of M
alone put a stretched arm's fastest mode beyond the RK4 step's stability, measured: it
diverged), plus the model's static torque at the measured state
(gravity and springs on the motor rows); the torque is clipped to the robot's limits
(``<limit effort>``, where set). :func:`run_excitation` runs it on the plant the user
names (engine, model error, sensor noise), with the sensor's readings in the result,
exactly as ``track`` runs a controller.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from ..control.contract import ControllerBase
from ..errors import SettingsError
from ..model.dynamics import PartitionedDynamics
from ..model.robot import Robot
from ..sim.result import SimulationResult
from ..sim.simulator import SimulationSettings, simulate
from ..task.trajectory import StraightLine


@dataclass(frozen=True)
class ExcitationSettings:
    """The excitation motion.

    Attributes:
        duration_s: Length of the motion [s].
        base_frequency_hz: f0 [Hz]; every frequency is a multiple of it.
        harmonics: Harmonics per joint.
        amplitude_rad: Peak deviation of each motor-driven joint from q0 [rad or m].
        limit_margin: Fraction of the distance from q0 to a joint limit the motion may use.
        bandwidth_hz: The PD's closed-loop frequency f_c [Hz].
        damping_ratio: The PD's zeta.
        ramp_s: Length of the envelope's rise and fall [s].
        passive_amplitude_rad: Largest swing of a passive joint the linearised model
            predicts; the references are scaled down until it holds [rad or m].
    """

    duration_s: float = 12.0
    base_frequency_hz: float = 0.2
    harmonics: int = 4
    amplitude_rad: float = 0.3
    limit_margin: float = 0.8
    bandwidth_hz: float = 4.0
    damping_ratio: float = 0.7
    ramp_s: float = 1.0
    passive_amplitude_rad: float = 0.5

    def __post_init__(self) -> None:
        for name in ("duration_s", "base_frequency_hz", "amplitude_rad", "bandwidth_hz",
                     "damping_ratio", "passive_amplitude_rad"):  # fmt: skip
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
                raise SettingsError(f"excitation {name}", value, "a positive number")
        if not (0 < self.limit_margin <= 1):
            raise SettingsError("excitation limit_margin", self.limit_margin, "in (0, 1]")
        if not (isinstance(self.harmonics, int) and self.harmonics >= 1):
            raise SettingsError("excitation harmonics", self.harmonics, "an integer >= 1")
        if not (0 <= self.ramp_s <= self.duration_s / 2):
            raise SettingsError("excitation ramp_s", self.ramp_s, "in [0, duration_s / 2]")


class MultiSine:
    """The references q_ref(t) of the motor-driven joints, with q_ref' and q_ref''.

    Args:
        q0: Start joint positions of the motor-driven joints, shape (m,).
        amplitudes: Peak deviation per joint [rad], shape (m,).
        settings: The excitation.
    """

    def __init__(self, q0: np.ndarray, amplitudes: np.ndarray, settings: ExcitationSettings):
        self.q0 = np.asarray(q0, dtype=float)
        m = self.q0.size
        self.settings = settings
        n = settings.harmonics
        k = np.array([[j + 1 + i * m for i in range(n)] for j in range(m)], dtype=float)
        self.omega = 2 * np.pi * settings.base_frequency_hz * k  # (m, n)
        i = np.arange(1, n + 1)
        self.phase = -np.pi * i * (i - 1) / n  # Schroeder phases, (n,)
        weights = 1.0 / k
        grid = np.linspace(0.0, 1.0 / settings.base_frequency_hz, 4001)
        shape = np.sin(self.omega[:, :, None] * grid + self.phase[None, :, None])
        peak = np.abs(np.einsum("jn,jnt->jt", weights, shape)).max(axis=1)
        self.coefficients = weights * (np.asarray(amplitudes) / peak)[:, None]
        """Each harmonic's amplitude, shape (m, n) [rad]."""

    def scaled(self, factor: float) -> MultiSine:
        """The same references with every amplitude times ``factor``."""
        out = MultiSine.__new__(MultiSine)
        out.__dict__.update(self.__dict__)
        out.coefficients = self.coefficients * factor
        return out

    def _envelope(self, t: float) -> tuple[float, float, float]:
        """e(t), e', e'': a raised-cosine rise over ramp_s and fall before the end."""
        s = self.settings
        ramp, end = s.ramp_s, s.duration_s
        if ramp == 0:
            return 1.0, 0.0, 0.0
        if t < ramp or t > end - ramp:
            u = t / ramp if t < ramp else (end - t) / ramp
            if u <= 0:
                return 0.0, 0.0, 0.0
            sign = 1.0 if t < ramp else -1.0
            w = np.pi / ramp
            return (
                0.5 - 0.5 * math.cos(np.pi * u),
                sign * 0.5 * w * math.sin(np.pi * u),
                0.5 * w * w * math.cos(np.pi * u),
            )
        return 1.0, 0.0, 0.0

    def __call__(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(q_ref, q_ref', q_ref'') of the motor-driven joints at t [s]."""
        arg = self.omega * t + self.phase
        c = self.coefficients
        s0 = np.sum(c * np.sin(arg), axis=1)
        s1 = np.sum(c * self.omega * np.cos(arg), axis=1)
        s2 = -np.sum(c * self.omega**2 * np.sin(arg), axis=1)
        e, de, dde = self._envelope(t)
        return self.q0 + e * s0, de * s0 + e * s1, dde * s0 + 2 * de * s1 + e * s2


class ExcitationController(ControllerBase):
    """A PD with static compensation tracking :class:`MultiSine` (a
    :class:`~predictive_control.control.contract.Controller`: no plans, no open-loop fast
    path; the torque limits are applied here, by clipping).

    Args:
        dynamics: The model (mass matrix for the gains, static torque).
        references: The motor-driven joints' references.
        settings: The excitation (PD bandwidth and damping).
        torque_limits: Largest |input| per motor [N m] (inf: unlimited), shape (m,).
    """

    name = "excitation-pd"

    def __init__(
        self,
        dynamics: PartitionedDynamics,
        references: MultiSine,
        settings: ExcitationSettings,
        torque_limits: np.ndarray,
    ):
        robot = dynamics.robot
        self._dynamics = dynamics.create_data()  # a workspace of its own (not the plant's)
        self._refs = references
        self._act = robot.actuated_v
        M = self._dynamics.mass_matrix(_start(robot, references))
        u, a = robot.passive_v, self._act
        felt = M[np.ix_(a, a)]
        if u.size:  # what the motors feel with the passive joints free (Schur complement)
            felt = felt - M[np.ix_(a, u)] @ np.linalg.solve(M[np.ix_(u, u)], M[np.ix_(u, a)])
        w = 2 * np.pi * settings.bandwidth_hz
        self._kp = felt * w * w
        self._kd = felt * 2 * settings.damping_ratio * w
        self._input = np.linalg.pinv(robot.H[self._act])
        """Joint torques on the motor-driven joints -> motor inputs, shape (m, m)."""
        self._limits = torque_limits
        self._static = dynamics.static_force_varies

    def reset(self, t0: float, q: np.ndarray, v: np.ndarray) -> None:
        """Nothing to plan."""

    def update(self, t: float, q: np.ndarray, v: np.ndarray, acceleration) -> None:
        """Nothing to plan."""

    def torque(self, t: float, q: np.ndarray, v: np.ndarray) -> np.ndarray:
        """PD on the motor-driven joints plus the static torque, clipped [N m]."""
        q_ref, v_ref, _ = self._refs(t)
        joint = self._kp @ (q_ref - q[self._act]) + self._kd @ (v_ref - v[self._act])
        u = self._input @ joint
        if self._static:
            u = u + self._dynamics.static_torque(q)
        return np.clip(u, -self._limits, self._limits)


def passive_swing(dynamics: PartitionedDynamics, q0: np.ndarray, refs: MultiSine) -> np.ndarray:
    """The passive joints' swing [rad] that the linearised model at q0 predicts for the
    references, shape (f - m,): each harmonic of each motor-driven joint drives the passive
    rows ``M_uu q_u'' + C_u q_u' + K_u q_u = -M_ua q_a''`` (K_u the springs plus the
    gravity's stiffness on the passive joints), and the magnitudes are summed (a bound)."""
    robot = dynamics.robot
    u, a = robot.passive_v, robot.actuated_v
    if u.size == 0:
        return np.zeros(0)
    model, data = robot.model, robot.model.createData()
    M = dynamics.mass_matrix(q0)
    dK, dC = robot.passive_torque_derivatives()
    gravity = pin.computeGeneralizedGravityDerivatives(model, data, q0)
    K = gravity[np.ix_(u, u)] - dK[np.ix_(u, u)]
    C = -dC[np.ix_(u, u)]
    swing = np.zeros(u.size)
    for j in range(a.size):
        for w, amplitude in zip(refs.omega[j], refs.coefficients[j]):
            G = np.linalg.solve(-w * w * M[np.ix_(u, u)] + 1j * w * C + K, w * w * M[u, a[j]])
            swing += np.abs(G) * abs(amplitude)
    return swing


def _start(robot: Robot, refs: MultiSine) -> np.ndarray:
    q = robot.neutral()
    q[robot.actuated_v] = refs.q0
    return q


def joint_amplitudes(robot: Robot, q0: np.ndarray, settings: ExcitationSettings) -> np.ndarray:
    """The peak deviation of each motor-driven joint: ``amplitude_rad``, or less where a
    joint limit of the robot file is nearer than that (``limit_margin`` of the distance).

    Raises:
        SettingsError: q0 is at or beyond a joint limit.
    """
    model = robot.model
    out = []
    names = robot.joint_names_by_velocity
    for iv in robot.actuated_v:
        lower = model.lowerPositionLimit[iv] if model.nq == model.nv else -np.inf
        upper = model.upperPositionLimit[iv] if model.nq == model.nv else np.inf
        room = min(q0[iv] - lower, upper - q0[iv])
        if room <= 0:
            raise SettingsError(
                "q0", float(q0[iv]), f"joint {names[iv]} starts at or beyond its limit "
                f"[{lower:g}, {upper:g}]; start the excitation inside the limits",
            )  # fmt: skip
        out.append(min(settings.amplitude_rad, settings.limit_margin * room))
    return np.array(out)


def run_excitation(
    robot: Robot,
    q0: np.ndarray | None = None,
    settings: ExcitationSettings = ExcitationSettings(),
    *,
    torque_limits: dict[str, float] | None = None,
    dt_s: float = 1e-3,
    progress=None,
    **plant_options,
) -> SimulationResult:
    """Run the excitation on the plant and return its record.

    Args:
        robot: The model (the controller's: the PD's gains and static torque).
        q0: Start configuration (default: the neutral one, springs at rest).
        settings: The motion.
        torque_limits: Largest |tau| per motor-driven joint [N m] (default: the file's
            ``<limit effort>``, 0 there = unlimited).
        dt_s: Plant step [s].
        progress: Called with the simulated time.
        plant_options: ``plant``, ``plant_robot``, ``plant_scale``, ``noise_q``,
            ``noise_v``, ``seed`` of :func:`~predictive_control.sim.simulator.simulate`.
    """
    dynamics = PartitionedDynamics(robot)
    q0 = robot.neutral() if q0 is None else np.asarray(q0, dtype=float)
    refs = MultiSine(q0[robot.actuated_v], joint_amplitudes(robot, q0, settings), settings)
    swing = passive_swing(dynamics, q0, refs)
    if swing.size and swing.max() > settings.passive_amplitude_rad:
        refs = refs.scaled(settings.passive_amplitude_rad / float(swing.max()))
    limits = _limits(robot, torque_limits or {})
    controller = ExcitationController(dynamics, refs, settings, limits)
    tcp = dynamics.tcp_position(q0)
    hold = StraightLine(start=list(tcp), end=list(tcp), duration_s=settings.duration_s)
    meta = {
        "method": controller.name,
        "robot": robot.name,
        "robot_source": robot.source,
        "passive_joints": robot.passive_summary(),
        "tcp_frame": robot.tcp_frame,
        "excitation": {k: getattr(settings, k) for k in settings.__dataclass_fields__},
        "q0": [float(x) for x in q0],
        "reference_amplitudes_rad": [float(x) for x in np.abs(refs.coefficients).sum(axis=1)],
        "passive_swing_predicted_rad": [float(x) for x in passive_swing(dynamics, q0, refs)],
    }
    sim = SimulationSettings(duration_s=settings.duration_s, dt_s=dt_s)
    return simulate(dynamics, controller, hold, q0, settings=sim, progress=progress, meta=meta,
                    **plant_options)  # fmt: skip


def _limits(robot: Robot, given: dict[str, float]) -> np.ndarray:
    """|tau| bound per motor: the given ones, else the file's effort (0: unlimited)."""
    names = robot.joint_names_by_velocity
    model = robot.model
    out = []
    for col in range(robot.n_actuators):
        iv = int(np.argmax(np.abs(robot.H[:, col])))
        name = names[iv]
        effort = float(model.effortLimit[iv]) if model.effortLimit.size > iv else 0.0
        value = given.get(name, effort if effort > 0 else np.inf)
        out.append(value)
    unknown = set(given) - {names[int(np.argmax(np.abs(robot.H[:, c])))]
                            for c in range(robot.n_actuators)}  # fmt: skip
    if unknown:
        raise SettingsError("torque_limits", sorted(unknown), "not motor-driven joints")
    return np.array(out)
