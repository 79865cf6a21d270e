"""What the peers' chain scaling studies share (issue 22): cases, repeats, ratios, figure.

The scaling study runs planar chains of f = 2..12 links with alternating passive joints
(``alternating_chain``), a 2 cm half circle in 2 s from a start bent 0.3 rad at every
motor, at rest, 2.5 s closed loop on our RK4 1 ms plant, and the 3DoF benchmark arm over
the same 2.5 s as the base; per problem one peer case beside ours H 0.4 s / K 16.
``benchmarks/peer_acados.py --scaling`` runs it with acados, ``benchmarks/
peer_crocoddyl_scaling.py`` with Crocoddyl (each in its own environment, so each in its
own process).

Every repeat runs every case once, in turn (interleaved); every time figure is the median
over the repeats of a run's mean (or median), and the ratios ours / peer are medians of
the ratios within a repeat (this shared machine's speed drifts). A peer's ratios are
against ours of the same run only.

    python benchmarks/scaling_study.py --plot docs/figures/scaling_peers.png \
        docs/peer_acados.json docs/peer_crocoddyl_scaling.json   # the figure of both

The figure needs only the recorded JSONs (and matplotlib), neither peer.
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import tempfile
from collections.abc import Callable
from pathlib import Path

from predictive_control import HalfCircle, MultiSegmentSettings, load_robot
from predictive_control.errors import PredictiveControlError
from predictive_control.experiments import registry
from predictive_control.experiments.benchmark_arms import load_benchmark
from predictive_control.experiments.scenario import TrackingProblem
from predictive_control.model.dynamics import PartitionedDynamics
from predictive_control.model.planar_chain import alternating_chain, planar_chain_urdf
from predictive_control.sim.simulator import SimulationSettings

OURS = "vpc-multisegment"
TIME_KEYS = ("t_opt_mean_s", "t_opt_median_s", "t_opt_max_s", "t_sim_s")
"""Time figures of every run (t_opt: the whole plan / re-plan call) [s]."""
CHAIN_RADIUS_M = 0.02
CHAIN_PATH_S = 2.0
CHAIN_RUN_S = 2.5
CHAIN_BEND_RAD = 0.3
PEERS = {
    "acados": {
        "label": "acados 40 x 10 ms",
        "times": (
            ("t_opt_mean_s", "whole re-plan call", "-"),
            ("acados_time_tot_mean_s", "its time_tot", ":"),
        ),
        "ratio": "t_opt_to_acados_wall",
        "marker": "s",
        "color": "C1",
    },
    "crocoddyl": {
        "label": "Crocoddyl 40 x 10 ms",
        "times": (
            ("t_opt_mean_s", "whole re-plan call", "-"),
            ("crocoddyl_fddp_mean_s", "its FDDP call", ":"),
        ),
        "ratio": "t_opt_to_crocoddyl_wall",
        "marker": "^",
        "color": "C2",
    },
}
"""Per peer (a row's ``kind``): the time figures drawn, the ratio ours / peer drawn."""


def add_study_arguments(parser: argparse.ArgumentParser, json_default: str) -> None:
    """The options both peers' studies take: --json, --repeats, --max-links, --quick and
    --plot."""
    parser.add_argument("--json", type=Path, default=Path(json_default))
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--max-links", type=int, default=12)
    parser.add_argument("--quick", action="store_true", help="short runs (smoke test)")
    parser.add_argument("--plot", type=Path, help="this run's scaling figure (PNG)")


class Case:
    """One configuration: builds its controller once, runs it on a problem per repeat.

    Subclasses add a peer's own figures per run (:meth:`own_figures`) and once
    (:meth:`own_summary`)."""

    def __init__(self, label, kind, problem: TrackingProblem, make, duration_s, info):
        self.label, self.kind, self.problem = label, kind, problem
        self.duration_s, self.info = duration_s, info
        self.controller = make(problem)
        self.runs: list[dict] = []
        self.first: dict | None = None

    def own_figures(self) -> dict:
        """The controller's own figures of the last run (none here)."""
        return {}

    def own_summary(self) -> dict:
        """Figures of the controller recorded once (none here)."""
        return {}

    def run(self) -> dict:
        result = self.problem.simulate(
            self.controller, SimulationSettings(duration_s=self.duration_s)
        )
        row = result.summary()
        figures = {k: row[k] for k in TIME_KEYS}
        figures.update(self.own_figures())
        if self.first is None:
            self.first = {
                k: row.get(k)
                for k in ("status", "rms_error_m", "max_error_m", "achieved_cost", "message")
            }
            self.first["max_abs_torque_Nm"] = row["max_abs_torque_Nm"]
        elif row["rms_error_m"] != self.first["rms_error_m"]:
            raise PredictiveControlError(f"{self.label}: the repeats disagree on the error")
        self.runs.append(figures)
        return row

    def summary(self) -> dict:
        out = {"label": self.label, "kind": self.kind, **self.info, **self.first}
        for key in self.runs[0]:
            values = [r[key] for r in self.runs if r.get(key) is not None]
            out[key] = statistics.median(values) if values else None
        out.update(self.own_summary())
        out["runs"] = self.runs
        return out


def ours_maker(horizon_s: float, segments: int, limits=None, torque_bounds="penalty"):
    """(problem -> our multi-segment controller, its settings); limits: |tau| bounds of
    the 3DoF arm's A1, A2 [N m] or None, held by penalty rows or hard bounds
    (``MultiSegmentSettings.torque_bounds``)."""
    settings = MultiSegmentSettings(
        horizon_s=horizon_s,
        segments=segments,
        torque_limits=None if limits is None else {"A1": limits[0], "A2": limits[1]},
        torque_bounds=torque_bounds,
    )
    return lambda problem: registry.make_controller(OURS, problem, settings), settings


def chain_problem(n_links: int, directory: Path) -> TrackingProblem:
    """A planar chain with alternating passive joints, bent at its motors (0.3 rad each),
    springs relaxed, at rest; a 2 cm half circle in 2 s from its TCP."""
    path = directory / f"chain{n_links}.urdf"
    path.write_text(planar_chain_urdf(alternating_chain(n_links)))
    robot = load_robot(path)
    q0 = robot.neutral().copy()
    q0[robot.actuated_v] += CHAIN_BEND_RAD
    tcp = PartitionedDynamics(robot).tcp_position(q0)
    centre = (tcp[0] - CHAIN_RADIUS_M, tcp[1])
    path_ = HalfCircle(center=centre, radius=CHAIN_RADIUS_M, duration_s=CHAIN_PATH_S)
    problem = TrackingProblem(robot, PartitionedDynamics(robot))
    return problem.with_trajectory(path_, q0=q0)


def scaling_cases(
    max_links: int, duration_s: float, peer_case: Callable[[str, TrackingProblem, float], Case]
) -> list[Case]:
    """Per problem (the 3DoF arm, then the chains f = 2..max_links) the peer's case
    (``peer_case(name, problem, duration_s)``, whose ``info`` both rows carry) and ours
    H 0.4 s / K 16, in that order."""
    directory = Path(tempfile.mkdtemp())
    problems = [("3dof", load_benchmark("3dof"))] + [
        (f"chain f={n}", chain_problem(n, directory)) for n in range(2, max_links + 1)
    ]
    cases = []
    for name, problem in problems:
        peer = peer_case(name, problem, duration_s)
        make, _ = ours_maker(0.4, 16)
        ours = Case(f"{name} ours H 0.4 / K 16", "ours", problem, make, duration_s, peer.info)
        cases += [peer, ours]
    return cases


def run_repeats(cases: list[Case], repeats: int) -> None:
    """Every case once per repeat, in turn; a line per run on stderr."""
    for repeat in range(repeats):
        for case in cases:
            row = case.run()
            last = case.runs[-1]
            own = [f"{k[:-7]} {1e3 * v:.3f} ms" for k, v in last.items()
                   if k not in TIME_KEYS and k.endswith("_mean_s") and v is not None]  # fmt: skip
            print(
                f"[{repeat + 1}/{repeats}] {case.label}: {row['status']}, RMS "
                f"{1e3 * (row['rms_error_m'] or float('nan')):.3f} mm, t_opt mean "
                f"{1e3 * (last['t_opt_mean_s'] or float('nan')):.3f} ms"
                + "".join(", " + text for text in own),
                file=sys.stderr,
                flush=True,
            )


def ratios(ours: Case, peer: Case, name: str, keys: dict[str, str]) -> dict:
    """ours / peer of the mean times per repeat (their medians and ranges), for each
    ``ratio name: the peer's figure`` of ``keys`` against our t_opt, and the RMS ratio
    ``rms_ours_to_<name>``; empty unless both runs are ok."""
    if ours.first["status"] != "ok" or peer.first["status"] != "ok":
        return {}
    out = {}
    for key, theirs in keys.items():
        per = [a["t_opt_mean_s"] / b[theirs] for a, b in zip(ours.runs, peer.runs)]
        out[key] = statistics.median(per)
        out[key + "_range"] = [min(per), max(per)]
    out[f"rms_ours_to_{name}"] = ours.first["rms_error_m"] / peer.first["rms_error_m"]
    return out


def scaling_rows(cases: list[Case], name: str, keys: dict[str, str], peer_key: str) -> list[dict]:
    """The scaling cases' rows (pairs peer, ours), ours with its ratios to the peer
    (:func:`ratios`), each with its time (``peer_key`` for the peer, t_opt for ours) as
    a ratio to the 3DoF arm's of the same repeat (the first pair)."""
    rows = [c.summary() for c in cases]
    base_peer, base_ours = cases[0], cases[1]
    for i in range(0, len(cases), 2):
        peer, ours = cases[i], cases[i + 1]
        rows[i + 1]["ratios"] = ratios(ours, peer, name, keys)
        for row, case, base, key in ((rows[i], peer, base_peer, peer_key),
                                     (rows[i + 1], ours, base_ours, "t_opt_mean_s")):  # fmt: skip
            per = [a[key] / b[key] for a, b in zip(case.runs, base.runs)
                   if a.get(key) is not None and b.get(key)]  # fmt: skip
            row["time_to_3dof"] = statistics.median(per) if per else None
    return rows


def series(rows: list[dict], kind: str, key: str) -> tuple[list[int], list[float], str]:
    """(f, the figure ``key``, a note of the chains left out) of the ok chain rows of a
    kind; a chain whose run is not ok (diverged, left a joint limit) is left out."""
    chains = [r for r in rows if r["robot"].startswith("chain") and r["kind"] == kind]
    ok = [r for r in chains if r["status"] == "ok" and r.get(key) is not None]
    failed = [f"{r['f']} ({r['status']})" for r in chains if r["status"] != "ok"]
    note = f" (left out: f = {', '.join(failed)})" if failed else ""
    return [r["f"] for r in ok], [r[key] for r in ok], note


def ratio_series(rows: list[dict], key: str) -> tuple[list[int], list[float], list[list[float]]]:
    """(f, median, [min, max]) of ours' ratio ``key`` to the peer of the same run, over the
    chains where both runs are ok (the others have no ratios)."""
    ours = [r for r in rows if r["robot"].startswith("chain") and r["kind"] == "ours"]
    have = [r for r in ours if r.get("ratios", {}).get(key) is not None]
    return ([r["f"] for r in have], [r["ratios"][key] for r in have],
            [r["ratios"][key + "_range"] for r in have])  # fmt: skip


def plot_scaling(studies: list[list[dict]], path: Path) -> None:
    """The scaling figure of one or more studies (each one run's rows: one peer beside
    ours): per chain length f the mean time per re-plan, the RMS error and ours / peer
    within the same run; ours drawn from the first study (filled; its RMS stands for all,
    our runs being deterministic), ours' times in the other runs hollow; the 3DoF arm's
    figures dashed; runs that are not ok left out (said in the legend)."""
    from matplotlib.figure import Figure
    from matplotlib.ticker import FuncFormatter

    fig = Figure(figsize=(15, 6.2), dpi=110)
    time_ax, rms_ax, ratio_ax = fig.subplots(1, 3)
    for index, rows in enumerate(studies):
        peer = next(r["kind"] for r in rows if r["kind"] != "ours")
        spec, color = PEERS[peer], f"C{index + 1}"
        base = {r["kind"]: r for r in rows if r["robot"] == "3dof"}
        label = rows[0].get("peer_label", spec["label"])
        f, t, note = series(rows, "ours", "t_opt_mean_s")
        run = "" if len(studies) == 1 else f" (in the run of {label})"
        ours_style = {"marker": "o"}
        if index > 0:  # ours of another run: hollow, the peer's marker
            ours_style = {"marker": spec["marker"], "mfc": "none", "ls": "none"}
        time_ax.semilogy(f, [1e3 * x for x in t], color="C0", **ours_style,
                         label=f"ours H 0.4 s / K 16{run}{note}")  # fmt: skip
        if index == 0:
            time_ax.axhline(1e3 * base["ours"]["t_opt_mean_s"], color="C0", ls="--", lw=0.7)
            f, e, note = series(rows, "ours", "rms_error_m")
            rms_ax.semilogy(f, [1e3 * x for x in e], color="C0", label=f"ours{note}", **ours_style)
        for key, text, style in spec["times"]:
            f, t, note = series(rows, peer, key)
            time_ax.semilogy(f, [1e3 * x for x in t], ls=style, marker=spec["marker"],
                             color=color, label=f"{label}, {text}{note}")  # fmt: skip
        time_ax.axhline(1e3 * base[peer]["t_opt_mean_s"], color=color, ls="--", lw=0.7)
        f, e, note = series(rows, peer, "rms_error_m")
        rms_ax.semilogy(f, [1e3 * x for x in e], marker=spec["marker"], color=color,
                        label=f"{label}{note}")  # fmt: skip
        f, r, spans = ratio_series(rows, spec["ratio"])
        errors = [[x - s[0] for x, s in zip(r, spans)], [s[1] - x for x, s in zip(r, spans)]]
        ratio_ax.errorbar(f, r, yerr=errors, marker=spec["marker"], color=color, capsize=3,
                          label=f"ours / {label}, whole calls")  # fmt: skip
        ratio = base["ours"].get("ratios", {}).get(spec["ratio"])
        if ratio is not None:
            ratio_ax.axhline(ratio, color=color, ls="--", lw=0.7)
    ratio_ax.set_yscale("log")
    plain = FuncFormatter(lambda y, _: f"{y:g}")
    ratio_ax.yaxis.set_major_formatter(plain)
    ratio_ax.yaxis.set_minor_formatter(plain)
    ratio_ax.tick_params(axis="y", which="minor", labelsize=7)
    ratio_ax.axhline(1.0, color="k", lw=0.5)
    for ax, ylabel, title in (
        (time_ax, "mean time per re-plan [ms]", "solve time (dashed: the 3DoF arm)"),
        (rms_ax, "RMS tracking error [mm]", "accuracy, 2 cm half circle in 2 s"),
        (
            ratio_ax,
            "ours / peer [-]",
            "ours / peer within one run: median of repeats (bars: range)",
        ),
    ):
        ax.set_xlabel("chain DoF f [-]")
        ax.set_ylabel(ylabel)
        ax.set_title(title, fontsize=9)
        ax.legend(fontsize=6, loc="upper center", bbox_to_anchor=(0.5, -0.14))
    fig.tight_layout()
    fig.savefig(path)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "jsons", type=Path, nargs="+", help="recorded studies ('scaling' rows); ours from the first"
    )
    parser.add_argument("--plot", type=Path, required=True, help="the figure (PNG)")
    args = parser.parse_args(argv)
    studies = []
    for path in args.jsons:
        try:
            studies.append(json.loads(path.read_text())["scaling"])
        except (OSError, ValueError, KeyError) as exc:
            print(f"error: {path}: no scaling rows ({exc!r}); record one with --scaling",
                  file=sys.stderr)  # fmt: skip
            return 2
    plot_scaling(studies, args.plot)
    print(f"wrote {args.plot}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
