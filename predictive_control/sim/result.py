"""Results of a closed-loop simulation: time series, metrics, and files that survive crashes.

A :class:`SimulationResult` holds its time series with time on axis 0, the settings that
produced it, and saves itself as ``result.npz`` plus ``summary.json``. Both files are
written atomically (temporary file in the same directory, then ``os.replace``), so an
interruption never leaves a truncated file behind.
"""

from __future__ import annotations

import json
import math
import os
import tempfile
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ..model.joint_limits import JointLimits

PAPER_WINDOW_S = 7.0
"""The window [0, T + 2 s] in which the paper's predictive-method figures are reproduced."""


@dataclass
class SimulationResult:
    """Time series of one closed-loop run (time on axis 0).

    Attributes:
        t: Sample times [s], shape (N,).
        q: Configurations, shape (N, nq) [rad or m].
        v: Velocities, shape (N, f) [rad/s].
        a: Accelerations, shape (N, f) [rad/s^2].
        tau: Actuator torques applied at the sample times, shape (N, m) [N m].
        tcp: TCP positions in the world, shape (N, 3) [m].
        desired: Desired outputs r_d(t), shape (N, l) [m].
        output: Realised outputs r(q(t)) on the same axes, shape (N, l) [m].
        section_t: Start times of the controller's sections (re-plans), shape (S,) [s].
        t_opt: Solve time of each section, shape (S,) [s].
        t_sim_s: Wall time of the whole simulation [s].
        status: "ok", "poor" (the run ended but its max error exceeds the tolerance set by
            :meth:`apply_error_tolerance`), "limit" (the run ended but its motion left a
            joint's position or velocity range: :meth:`apply_joint_limits`), "diverged"
            or "interrupted".
        diverged_at_s: Time of divergence [s] or None.
        message: Human-readable note on the status.
        meta: Settings, robot and method names that produced the run.
        q_measured: The configurations the controller measured at the sample times, shape
            (N, nq), when the sensor was noisy (:mod:`~predictive_control.sim.noise`); None
            when it measured the plant's state (``q``).
        v_measured: The velocities it measured, shape (N, f), or None likewise.
    """

    t: np.ndarray
    q: np.ndarray
    v: np.ndarray
    a: np.ndarray
    tau: np.ndarray
    tcp: np.ndarray
    desired: np.ndarray
    output: np.ndarray
    section_t: np.ndarray
    t_opt: np.ndarray
    t_sim_s: float = 0.0
    status: str = "ok"
    diverged_at_s: float | None = None
    message: str = ""
    meta: dict[str, Any] = field(default_factory=dict)
    q_measured: np.ndarray | None = None
    v_measured: np.ndarray | None = None

    ARRAYS = ("t", "q", "v", "a", "tau", "tcp", "desired", "output", "section_t", "t_opt")
    OPTIONAL_ARRAYS = ("q_measured", "v_measured")
    """Saved only when present (a noisy sensor's readings)."""

    # -- metrics ------------------------------------------------------------------------
    @property
    def error(self) -> np.ndarray:
        """Tracking error |E_r| = |r_d - r(q)| at every sample [m], shape (N,)."""
        return np.linalg.norm(self.desired - self.output, axis=1)

    def window(self, t_end: float | None) -> np.ndarray:
        """Boolean mask of the samples with t <= t_end (all samples for None)."""
        if t_end is None:
            return np.ones(self.t.shape, dtype=bool)
        return self.t <= t_end + 1e-9

    def rms_error(self, t_end: float | None = None) -> float:
        """RMS of |E_r| over [0, t_end] [m]."""
        e = self.error[self.window(t_end)]
        return float(np.sqrt(np.mean(e**2))) if e.size else math.nan

    def max_error(self, t_end: float | None = None) -> float:
        """max |E_r| over [0, t_end] [m]."""
        e = self.error[self.window(t_end)]
        return float(np.max(e)) if e.size else math.nan

    def max_abs_torque(self) -> list[float]:
        """max |tau_j| per actuator [N m]."""
        return [float(x) for x in np.max(np.abs(self.tau), axis=0)] if self.tau.size else []

    def rms_torque(self) -> list[float]:
        """RMS of tau_j per actuator [N m]."""
        return [float(x) for x in np.sqrt(np.mean(self.tau**2, axis=0))] if self.tau.size else []

    def achieved_cost(self, w_r: float, w_tau: float) -> float:
        """Closed-loop cost J = int (w_r^2 |E_r|^2 + w_tau^2 |tau|^2) dt (trapezoid rule)."""
        integrand = w_r**2 * self.error**2 + w_tau**2 * np.sum(self.tau**2, axis=1)
        return float(np.trapezoid(integrand, self.t)) if self.t.size > 1 else 0.0

    def torque_jumps(self) -> np.ndarray:
        """|tau(t_s^+) - tau(t_s^-)| at each section start after the first [N m], shape (S-1,).

        Measured as the change of the applied torque across the sample at the section
        start, minus the typical change between neighbouring samples.
        """
        if self.section_t.size < 2 or self.t.size < 3:
            return np.zeros(0)
        idx = np.searchsorted(self.t, self.section_t[1:] - 1e-9)
        idx = idx[(idx > 0) & (idx < self.t.size)]
        return np.linalg.norm(self.tau[idx] - self.tau[idx - 1], axis=1)

    def summary(self) -> dict[str, Any]:
        """The summary row (keys of ``benchmark --json``)."""
        w_r = self.meta.get("w_r")
        w_tau = self.meta.get("w_tau")
        t_opt = self.t_opt
        row: dict[str, Any] = {
            "arm": self.meta.get("arm", self.meta.get("robot")),
            "method": self.meta.get("method"),
            "rms_error_m": self.rms_error(),
            "max_error_m": self.max_error(),
            "rms_error_7s_m": self.rms_error(PAPER_WINDOW_S),
            "max_error_7s_m": self.max_error(PAPER_WINDOW_S),
            "max_abs_torque_Nm": self.max_abs_torque(),
            "rms_torque_Nm": self.rms_torque(),
            "t_opt_mean_s": float(np.mean(t_opt)) if t_opt.size else None,
            "t_opt_median_s": float(np.median(t_opt)) if t_opt.size else None,
            "t_opt_max_s": float(np.max(t_opt)) if t_opt.size else None,
            "t_sim_s": self.t_sim_s,
            "status": self.status,
            "diverged_at_s": self.diverged_at_s,
            "simulated_until_s": float(self.t[-1]) if self.t.size else 0.0,
            "message": self.message,
        }
        for key in ("path_reachable", "unreachable_from_s"):  # set by TrackingProblem
            if key in self.meta:
                row[key] = self.meta[key]
        if w_r is not None and w_tau is not None:
            row["achieved_cost"] = self.achieved_cost(float(w_r), float(w_tau))
        jumps = self.torque_jumps()
        row["torque_jump_mean_Nm"] = float(np.mean(jumps)) if jumps.size else None
        row["torque_jump_max_Nm"] = float(np.max(jumps)) if jumps.size else None
        return {k: _finite_or_none(v) for k, v in row.items()}

    def apply_error_tolerance(self, tolerance_m: float) -> bool:
        """Mark an ``ok`` run ``poor`` when its max |E_r| exceeds ``tolerance_m`` [m].

        The tolerance is kept in ``meta["max_error_tolerance_m"]``. Returns True when the
        run is (now) ``poor``.
        """
        self.meta["max_error_tolerance_m"] = float(tolerance_m)
        worst = self.max_error()
        if self.status == "ok" and math.isfinite(worst) and worst > tolerance_m:
            self.status = "poor"
            self.message = (
                f"max tracking error {1000 * worst:.1f} mm exceeds the tolerance "
                f"{1000 * tolerance_m:.1f} mm"
            )
        return self.status == "poor"

    def apply_joint_limits(self, limits: JointLimits | None) -> bool:
        """Mark a finished run (``ok`` or ``poor``) ``limit`` when its plant motion left a
        joint's position or velocity range; the message names each joint, when and by
        how much, and ``meta["joint_limit_violations"]`` lists them. Returns True when
        the run is (now) ``limit``."""
        if limits is None or not limits.any or self.status not in ("ok", "poor"):
            return self.status == "limit"
        found = limits.violations(self.t, self.q, self.v)
        self.meta["joint_limit_violations"] = [asdict(v) for v in found]
        if found:
            was = f"; {self.message}" if self.status == "poor" else ""
            self.status = "limit"
            self.message = "left a joint limit: " + "; ".join(v.describe() for v in found) + was
        return self.status == "limit"

    # -- files --------------------------------------------------------------------------
    def save(self, directory: str | os.PathLike[str]) -> Path:
        """Write ``result.npz`` and ``summary.json`` atomically into ``directory``."""
        out = Path(directory)
        out.mkdir(parents=True, exist_ok=True)
        arrays = {name: np.asarray(getattr(self, name)) for name in self.ARRAYS}
        for name in self.OPTIONAL_ARRAYS:
            if getattr(self, name) is not None:
                arrays[name] = np.asarray(getattr(self, name))
        header = {
            "t_sim_s": self.t_sim_s,
            "status": self.status,
            "diverged_at_s": self.diverged_at_s,
            "message": self.message,
            "meta": self.meta,
        }
        arrays["header_json"] = np.array(json.dumps(header, default=_json_default))
        summary = {**self.summary(), "meta": self.meta}
        text = json.dumps(summary, indent=2, default=_json_default) + "\n"
        # Both files are complete on disk before either replaces its predecessor, so the
        # pair on disk is never a new npz beside an old summary after a failed write.
        tmp_npz = _write_temp(out / "result.npz", lambda f: np.savez_compressed(f, **arrays))
        try:
            tmp_json = _write_temp(out / "summary.json", lambda f: f.write(text.encode()))
        except BaseException:
            os.unlink(tmp_npz)
            raise
        try:
            os.replace(tmp_npz, out / "result.npz")
            os.replace(tmp_json, out / "summary.json")
        finally:
            for tmp in (tmp_npz, tmp_json):
                if os.path.exists(tmp):
                    os.unlink(tmp)
        return out

    @classmethod
    def load(cls, directory: str | os.PathLike[str]) -> SimulationResult:
        """Read a result written by :meth:`save` (a directory or its ``result.npz``)."""
        path = Path(directory)
        if path.is_dir():
            path = path / "result.npz"
        with np.load(path, allow_pickle=False) as data:
            header = json.loads(str(data["header_json"]))
            arrays = {name: data[name] for name in cls.ARRAYS}
            arrays.update({name: data[name] for name in cls.OPTIONAL_ARRAYS if name in data})
        return cls(**arrays, **header)


def atomic_write(path: Path, write) -> None:
    """Write a file via a temporary file in the same directory and ``os.replace``."""
    tmp = _write_temp(path, write)
    try:
        os.replace(tmp, path)
    except BaseException:
        os.unlink(tmp)
        raise


def write_json(path: str | os.PathLike[str], doc: Any) -> Path:
    """Write ``doc`` as indented JSON (values JSON cannot hold as their ``str``), creating
    the parent directories, atomically (:func:`atomic_write`). Returns the path."""
    path = Path(path)
    text = json.dumps(doc, indent=2, default=str) + "\n"
    path.parent.mkdir(parents=True, exist_ok=True)
    atomic_write(path, lambda f: f.write(text.encode()))
    return path


def _umask() -> int:
    """The process's file-creation mask (read without changing it where the OS allows)."""
    try:
        with open("/proc/self/status", encoding="ascii") as status:
            for line in status:
                if line.startswith("Umask:"):
                    return int(line.split()[1], 8)
    except (OSError, ValueError):
        pass
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


def _write_temp(path: Path, write) -> str:
    """Write and fsync a temporary sibling of ``path``; return its name.

    ``mkstemp`` creates the file with mode 0600; it is given the mode an ordinary
    ``open`` would (0666 less the umask) before it replaces ``path``.
    """
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        os.fchmod(fd, 0o666 & ~_umask())
        with os.fdopen(fd, "wb") as f:
            write(f)
            f.flush()
            os.fsync(f.fileno())
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise
    return tmp


def _finite_or_none(value: Any) -> Any:
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, list):
        return [_finite_or_none(v) for v in value]
    return value


def _json_default(obj: Any) -> Any:
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    if isinstance(obj, (np.floating, np.integer)):
        return obj.item()
    return str(obj)
