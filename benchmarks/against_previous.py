"""This version against a previous one: the same figures, and the speed.

A refactoring must keep every figure bit for bit and cost no time. This script extracts the
package of a previous commit (``git archive`` of its ``predictive_control/`` into a cache
directory, importable as ``predictive_control_previous``: the package's imports are
relative), runs the same closed loops with both versions, alternating, and reports

* whether the trajectories are identical (q and tau of every step, exactly), and
* the ratio of this version's wall time to the previous one's, per case: the closed loop
  (``t_sim``) and the mean solve time, medians over the repeats.

    python benchmarks/against_previous.py --ref 8f5bf22 --json docs/against_previous.json

The previous version compiles its kernels once into its own cache (``--cache``). Each run
is a process of its own, the two versions alternating: two copies of the package in one
process do not compare, as numba's compiled code for the second one loaded runs several
times slower (measured 10x on the section builder ``_linear_models``, whichever copy is
second).

Both versions' kernels are compiled, in a process of their own, before the runs: a process
that compiles its kernels rounds otherwise than one that loads them from numba's cache
(the same source: on the 3DoF arm's paper run, q by up to 9e-13 rad and tau by 1e-9 N m,
from the first step), so only runs that load both from the cache compare bit for bit.
"""

from __future__ import annotations

import argparse
import importlib
import statistics
import subprocess
import sys
import tarfile
import tempfile
from pathlib import Path

import numpy as np

import predictive_control as current
from predictive_control.experiments.benchmark import machine_description
from predictive_control.sim.result import write_json

ROOT = Path(__file__).resolve().parents[1]
CASES = ("3dof vpc-multisegment", "3dof vpc-paper", "4dof vpc-multisegment", "ur5 suite")
"""The closed loops compared by default: the benchmark arms (10 s) and the real-arm
suite's UR5. Also: ``"chain <f>"`` (the scaling study's planar chain, 2.5 s, ours H 0.4 s
/ K 16), ``"flexible <H> <K>"`` (the flexible suite's c = 0.5 case, dichotomy) and
``"front <arm> <H> <K> [<basis order> [<linearisation>]]"`` (one configuration of ours on
the accuracy/speed front, an entry of ``FrontConfig.ours``: ``"front 3dof 1.15 44 1
end_average"``)."""


def previous_package(ref: str, cache: Path):
    """The package at commit ``ref``, imported as ``predictive_control_previous`` (cached
    by the commit's hash: a branch name such as ``main`` moves)."""
    commit = subprocess.run(["git", "-C", str(ROOT), "rev-parse", "--verify", f"{ref}^{{commit}}"],
                            check=True, capture_output=True, text=True).stdout.strip()  # fmt: skip
    target = cache / commit
    package = target / "predictive_control_previous"
    if not package.is_dir():
        target.mkdir(parents=True, exist_ok=True)
        with tempfile.TemporaryDirectory() as tmp:
            archive = Path(tmp) / "previous.tar"
            subprocess.run(["git", "-C", str(ROOT), "archive", "-o", str(archive), ref,
                            "predictive_control"], check=True)  # fmt: skip
            with tarfile.open(archive) as tar:
                tar.extractall(tmp, filter="data")
            (Path(tmp) / "predictive_control").rename(package)
    sys.path.insert(0, str(target))
    return importlib.import_module("predictive_control_previous")


def run(package, case: str):
    """One closed loop of ``case`` with ``package`` (either version)."""
    benchmark = importlib.import_module(f"{package.__name__}.experiments.benchmark")
    if case == "ur5 suite":
        suites = importlib.import_module(f"{package.__name__}.experiments.suites")
        (ur5,) = [c for c in suites.arm_cases() if c.case == "ur5"]
        return suites.run_suite_case(ur5)[0]
    if case.startswith("chain"):  # "chain <f>": the scaling study's chain, ours H 0.4 / K 16
        return run_chain(package, int(case.split()[1]))
    if case.startswith("flexible"):  # "flexible <H> <K>": the flexible suite's c = 0.5 case
        _, horizon_s, segments = case.split()
        return run_flexible(package, float(horizon_s), int(segments))
    if case.startswith("front"):
        return run_front(package, case)
    arm, method = case.split()
    return benchmark.run_case(arm, method)


def run_front(package, case: str):
    """``"front <arm> <H> <K> [<basis order> [<linearisation>]]"``: that configuration of
    the multi-segment controller as the front runs it (``FrontConfig.our_settings``, 10 s)."""
    name = package.__name__
    benchmark = importlib.import_module(f"{name}.experiments.benchmark")
    front = importlib.import_module(f"{name}.experiments.front")
    _, arm, horizon_s, segments, *more = case.split()
    entry = (float(horizon_s), int(segments), *(int(x) for x in more[:1]), *more[1:])
    (settings,) = front.FrontConfig(arm=arm, ours=(entry,)).our_settings()
    method = "vpc-multisegment"
    config = benchmark.BenchmarkConfig(arms=(arm,), methods=(method,), multisegment=settings)
    return benchmark.run_case(arm, method, config)


def run_chain(package, n_links: int):
    """The scaling study's chain case (``scaling_study.chain_problem``'s problem, 2.5 s)
    with ``package``'s own modules."""
    name = package.__name__
    chain = importlib.import_module(f"{name}.model.planar_chain")
    dynamics = importlib.import_module(f"{name}.model.dynamics")
    scenario = importlib.import_module(f"{name}.experiments.scenario")
    registry = importlib.import_module(f"{name}.experiments.registry")
    simulator = importlib.import_module(f"{name}.sim.simulator")
    path = Path(tempfile.mkdtemp()) / f"chain{n_links}.urdf"
    path.write_text(chain.planar_chain_urdf(chain.alternating_chain(n_links)))
    robot = package.load_robot(path)
    q0 = robot.neutral().copy()
    q0[robot.actuated_v] += 0.3
    tcp = dynamics.PartitionedDynamics(robot).tcp_position(q0)
    circle = package.HalfCircle(center=(tcp[0] - 0.02, tcp[1]), radius=0.02, duration_s=2.0)
    problem = scenario.TrackingProblem(robot, dynamics.PartitionedDynamics(robot))
    problem = problem.with_trajectory(circle, q0=q0)
    settings = package.MultiSegmentSettings(horizon_s=0.4, segments=16)
    controller = registry.make_controller("vpc-multisegment", problem, settings)
    return problem.simulate(controller, simulator.SimulationSettings(duration_s=2.5))


def run_flexible(package, horizon_s: float, segments: int):
    """The flexible suite's first case with the dichotomy solver at (H, K)."""
    name = package.__name__
    suites = importlib.import_module(f"{name}.experiments.suites")
    registry = importlib.import_module(f"{name}.experiments.registry")
    problem = next(iter(suites.flexible_suite().values())).build()
    settings = package.MultiSegmentSettings(
        horizon_s=horizon_s, segments=segments, segment_solver="dichotomy"
    )
    return problem.simulate(registry.make_controller("vpc-multisegment", problem, settings))


def worker(version: str, case: str, ref: str, cache: Path, out: Path) -> None:
    """One run in this process: its q, tau, t_sim and t_opt into ``out`` (npz)."""
    package = current
    if version == "previous":
        package = previous_package(ref, cache)
    importlib.import_module(f"{package.__name__}.experiments.warmup").load_kernels()
    result = run(package, case)
    np.savez(out, q=result.q, tau=result.tau, t_sim=result.t_sim_s, t_opt=result.t_opt)


def spawn(version: str, case: str, ref: str, cache: Path, out: Path) -> dict:
    command = [sys.executable, __file__, "--worker", version, "--case", case, "--ref", ref,
               "--cache", str(cache), "--out", str(out)]  # fmt: skip
    subprocess.run(command, check=True, capture_output=True)
    with np.load(out) as data:
        return {k: data[k] for k in data.files}


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--ref", default="8f5bf22", help="the previous commit")
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--cases", nargs="*", default=list(CASES))
    cache = Path.home() / ".cache" / "predictive-control" / "previous"
    parser.add_argument("--cache", type=Path, default=cache)
    parser.add_argument("--json", type=Path)
    parser.add_argument("--worker", choices=("previous", "current"), help=argparse.SUPPRESS)
    parser.add_argument("--case", help=argparse.SUPPRESS)
    parser.add_argument("--out", type=Path, help=argparse.SUPPRESS)
    parser.add_argument("--warm", choices=("previous", "current"), help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    if args.warm:
        package = current if args.warm == "current" else previous_package(args.ref, args.cache)
        importlib.import_module(f"{package.__name__}.experiments.warmup").load_kernels()
        return
    if args.worker:
        worker(args.worker, args.case, args.ref, args.cache, args.out)
        return
    previous_package(args.ref, args.cache)  # extracted once, before the runs
    for version in ("previous", "current"):  # both compiled and cached before any run
        subprocess.run([sys.executable, __file__, "--warm", version, "--ref", args.ref,
                        "--cache", str(args.cache)], check=True, capture_output=True)  # fmt: skip
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for case in args.cases:
            ratios_sim, ratios_opt, identical = [], [], True
            for i in range(args.repeats):
                order = ("previous", "current") if i % 2 == 0 else ("current", "previous")
                runs = {v: spawn(v, case, args.ref, args.cache, Path(tmp) / f"{v}.npz")
                        for v in order}  # fmt: skip
                old, new = runs["previous"], runs["current"]
                identical &= bool(np.array_equal(old["q"], new["q"])
                                  and np.array_equal(old["tau"], new["tau"]))  # fmt: skip
                ratios_sim.append(float(new["t_sim"] / old["t_sim"]))
                if old["t_opt"].size:
                    ratios_opt.append(float(np.mean(new["t_opt"]) / np.mean(old["t_opt"])))
            row = {
                "case": case,
                "identical": identical,
                "t_sim_ratio_median": statistics.median(ratios_sim),
                "t_sim_ratios": ratios_sim,
                "t_opt_mean_ratio_median": statistics.median(ratios_opt) if ratios_opt else None,
            }
            rows.append(row)
            opt = row["t_opt_mean_ratio_median"]
            shown = "-" if opt is None else f"{opt:.3f}"
            print(f"{case:24s} identical {identical!s:5s}  t_sim new/previous "
                  f"{row['t_sim_ratio_median']:.3f}  t_opt mean {shown}", flush=True)  # fmt: skip
    if args.json:
        write_json(args.json, {"ref": args.ref, "repeats": args.repeats,
                               "machine": machine_description(), "rows": rows})  # fmt: skip


if __name__ == "__main__":
    main()
