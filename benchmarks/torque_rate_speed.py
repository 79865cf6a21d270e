"""Solve time of the torque-rate variant: the compiled section solve against the numpy one.

One process, the same sections on both paths (interleaved): the 3DoF benchmark arm at
H = 0.4 s, K = 16 and a torque-rate weight w_d, linearisation points along a plausible
motion. Prints the median time of SectionSolver.solve (linearisation included, as in a
run) on each path and their ratio.

    python benchmarks/torque_rate_speed.py               # w_d = 1e-3, 200 solves each
    python benchmarks/torque_rate_speed.py --w-rate 0.003 --repeats 500
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from predictive_control import MultiSegmentSettings, TrackingTask
from predictive_control.experiments.benchmark_arms import load_benchmark
from predictive_control.experiments.warmup import load_kernels
from predictive_control.solvers.multisegment import SectionSolver


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--w-rate", type=float, default=1e-3, help="w_d [s/(N m)]")
    parser.add_argument("--segments", type=int, default=16, help="K")
    parser.add_argument("--horizon", type=float, default=0.4, help="H [s]")
    parser.add_argument("--repeats", type=int, default=200, help="solves per path")
    args = parser.parse_args(argv)
    load_kernels()
    bench = load_benchmark("3dof")
    dyn, task = bench.dynamics, TrackingTask(bench.trajectory)
    K, H = args.segments, args.horizon
    st = MultiSegmentSettings(segments=K, horizon_s=H, w_torque_rate=args.w_rate)
    solvers = {name: SectionSolver(dyn, task, st, solver=name) for name in ("compiled", "banded")}
    rng = np.random.default_rng(3)
    f = dyn.nv
    q = bench.q0 + rng.uniform(-0.4, 0.4, f)
    v, a = rng.uniform(-0.5, 0.5, f), rng.uniform(-2, 2, f)
    s = (np.arange(K) + 0.5) * H / K
    points = (q[None] + v[None] * s[:, None] + 0.5 * a[None] * s[:, None] ** 2,
              v[None] + a[None] * s[:, None], np.repeat(a[None], K, axis=0))  # fmt: skip
    tau0 = np.zeros(dyn.n_inputs)
    times: dict[str, list[float]] = {name: [] for name in solvers}
    for solver in solvers.values():  # one untimed solve each (caches, first calls)
        solver.solve(2.0, q, v, points, tau0)
    for _ in range(args.repeats):
        for name, solver in solvers.items():
            start = time.perf_counter()
            solver.solve(2.0, q, v, points, tau0)
            times[name].append(time.perf_counter() - start)
    median = {name: float(np.median(t)) for name, t in times.items()}
    for name, t in median.items():
        print(f"{name:9s} median {1e3 * t:7.3f} ms")
    print(f"numpy / compiled: {median['banded'] / median['compiled']:.1f}x")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
