"""acados against ours on the real-arm suite (UR5, UR10, Panda with gravity), in one
process (issue 22's floor: on each arm ours / acados time <= 1.0 at no worse RMS).

The cases are ``benchmark --suite arms``' (:func:`~predictive_control.experiments.suites.
arm_suite`): the UR5 and the Panda with two sprung joints each, the UR10 fully actuated,
half circles in 2-3 s, the file's torque limits. acados runs with the suite's settings
(``acados_tracking.ARM_SETTINGS``: 40 x 10 ms RK4 nodes, SQP-RTI, HPIPM, our cost terms
for each arm); ours twice, with the suite's real-time settings
(:data:`~predictive_control.experiments.suites.ARM_REAL_TIME_SETTINGS`: 50 ms segments
over 0.2-0.4 s) and with ``track``'s defaults (H 0.4 s, K 16: acados' horizon, 25 ms
segments), the same for every arm. Each repeat runs every case once, in turn
(interleaved); figures are medians over the repeats, ratios ours / acados medians of the
per-repeat ratios of the whole re-plan calls' mean times.

    python benchmarks/peer_acados_arms.py --json docs/peer_acados_arms.json

Needs the ``[acados]`` extra (and a C compiler; the spatial arms' solvers compile in
30-100 s the first time, cached after).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from predictive_control import MultiSegmentSettings
from predictive_control.experiments import registry
from predictive_control.experiments.benchmark import machine_description
from predictive_control.experiments.peers import AcadosMPC, PeerUnavailableError
from predictive_control.experiments.peers.acados_tracking import suite_cases
from predictive_control.experiments.suites import ARM_REAL_TIME_SETTINGS
from predictive_control.experiments.warmup import load_kernels
from predictive_control.sim.result import write_json

sys.path.insert(0, str(Path(__file__).resolve().parent))
from peer_acados import AcadosCase
from scaling_study import OURS, Case, ratios, run_repeats

DEFAULTS = MultiSegmentSettings()
"""``track``'s defaults (H 0.4 s, K 16)."""


def arm_cases(arms: tuple[str, ...], duration_scale: float) -> list[tuple[str, list[Case]]]:
    """Per arm: (arm, [acados, ours real-time, ours defaults])."""
    out = []
    for name, build, settings in suite_cases("arms"):
        if name not in arms:
            continue
        problem = build()
        duration_s = duration_scale * problem.default_duration_s()

        def acados(problem, settings=settings):
            note = lambda m: print(f"note: {m}", file=sys.stderr, flush=True)  # noqa: E731
            return AcadosMPC(problem.robot, problem.trajectory, settings, notify=note)

        info = {"robot": name, "horizon_s": settings.horizon_s}
        label = f"{name} acados {settings.describe()}"
        cases = [AcadosCase(label, "acados", problem, acados, duration_s, info)]
        for tag, st in (("real-time", ARM_REAL_TIME_SETTINGS[name]), ("defaults", DEFAULTS)):
            label = f"{name} ours H {st.horizon_s:g} / K {st.segments} ({tag})"
            make = lambda problem, st=st: registry.make_controller(OURS, problem, st)  # noqa: E731
            info = {"robot": name, "horizon_s": st.horizon_s, "segments": st.segments,
                    "settings": tag}  # fmt: skip
            cases.append(Case(label, "ours", problem, make, duration_s, info))
        out.append((name, cases))
    return out


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--json", type=Path, default=Path("peer_acados_arms.json"))
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--arms", nargs="*", default=["ur5", "ur10", "panda"])
    parser.add_argument("--quick", action="store_true", help="short runs (smoke test)")
    args = parser.parse_args(argv)
    load_kernels()
    try:
        groups = arm_cases(tuple(args.arms), 0.1 if args.quick else 1.0)
    except PeerUnavailableError as exc:
        print(f"acados unavailable: {exc}", file=sys.stderr)
        return 2
    cases = [c for _, group in groups for c in group]
    run_repeats(cases, 1 if args.quick else args.repeats)
    rows = []
    keys = {"t_opt_to_acados_wall": "t_opt_mean_s",
            "t_opt_to_acados_time_tot": "acados_time_tot_mean_s"}  # fmt: skip
    for _, (acados, *ours) in groups:
        rows.append(acados.summary())
        for case in ours:
            row = case.summary()
            row["ratios"] = ratios(case, acados, "acados", keys)
            rows.append(row)
    write_json(args.json, {"machine": machine_description(), "repeats": args.repeats,
                           "rows": rows})  # fmt: skip
    print(f"{'case':48} {'status':7} {'RMS mm':>8} {'t mean ms':>10} {'ours/acados t':>14}")
    for row in rows:
        r = row.get("ratios") or {}
        ratio = r.get("t_opt_to_acados_wall")
        rms = row["rms_error_m"]
        print(f"{row['label']:48} {row['status']:7} "
              f"{(rms or float('nan')) * 1e3:8.4f} {row['t_opt_mean_s'] * 1e3:10.3f} "
              + (f"{ratio:14.3f}" if ratio is not None else ""))  # fmt: skip
    print(f"rows written to {args.json}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
