"""Identification on a mismatched MuJoCo plant with sensor noise, then tracking with it.

For the 3DoF benchmark arm (its half circle, 10 s) and the UR5 with two passive wrist
springs and gravity (the README's task, 4 s), on the MuJoCo plant with the springs 20 %
softer, the payload link 20 % heavier (``tip``; the UR5's last link ``wrist_3_link``) and
encoder-like noise (1e-4 rad, 1e-2 rad/s), observer off:

1. the nominal run (the plant is the model, the same noise) and the mismatched run;
2. ``identify`` on the mismatched run's record, and on the record of the excitation motion
   (``identify --excite``, its defaults) run on the same plant: every passive joint's
   stiffness, damping and rest position and the payload's mass, against the plant's true
   values, with the floors of issue 24 (2 %, 10 %, 5e-3 rad, 5 %);
3. the robot file with the identified values (``--write-urdf``), tracking on the same
   mismatched plant: its RMS against the nominal run's (the floor asks 1.1x) and against
   the run of a model with the plant's true values on that plant (the best a model can
   do there: a softer spring and a heavier payload are harder to track, whatever the
   model).

    python benchmarks/identification.py --json docs/identification.json \
        --figure docs/figures/identification_ur5.png
"""

from __future__ import annotations

import argparse
import tempfile
import time
import warnings
from pathlib import Path

import numpy as np
import pinocchio as pin

from predictive_control import (
    HalfCircle,
    MeasurementNoise,
    MultiSegmentSettings,
    PassiveJoint,
    PlantSpec,
    RunOptions,
    Start,
    load_robot,
    track,
)
from predictive_control.experiments.benchmark import machine_description
from predictive_control.experiments.benchmark_arms import BENCHMARK_DURATION_S, load_benchmark
from predictive_control.experiments.warmup import load_kernels
from predictive_control.identification import identify
from predictive_control.identification.excitation import ExcitationSettings, run_excitation
from predictive_control.identification.report import summary
from predictive_control.identification.robot_file import write_identified_urdf
from predictive_control.model.model_error import ModelScale, scaled_robot
from predictive_control.model.physical_parameters import link_inertia
from predictive_control.sim.result import write_json

NOISE = {"noise_q": 1e-4, "noise_v": 1e-2, "seed": 0}
SENSOR = {"q_std_rad": 1e-4, "v_std_rad_s": 1e-2, "seed": 0}
"""NOISE as a MeasurementNoise (track's group)."""
"""The sensor noise of every run (issue 15's encoder-like noise)."""
STIFFNESS_FACTOR, MASS_FACTOR = 0.8, 1.2
"""The plant's model error."""
FLOORS = {"stiffness": 0.02, "damping": 0.10, "rest_position_rad": 5e-3, "mass": 0.05,
          "tracking_ratio": 1.1}  # fmt: skip
"""Issue 24's floors: relative errors, the rest position's absolute error, and the RMS of
tracking with the identified model over the nominal run's."""


def arms(workdir: Path) -> dict[str, dict]:
    """Each arm's model file, path, start, duration and payload link."""
    bench = load_benchmark("3dof")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        ur5 = load_robot(
            "ur5",
            passive=[
                PassiveJoint("wrist_1_joint", 20.0, 1.0, -1.8),
                PassiveJoint("wrist_2_joint", 10.0, 0.5, -1.57),
            ],
        )
    ur5_file = write_identified_urdf(
        ur5, workdir / "ur5_springs.urdf", ur5.passive_joints, note="UR5, passive wrist springs"
    )
    return {
        "3dof": {
            "model": bench.robot.source, "trajectory": bench.trajectory, "q0": bench.q0,
            "duration_s": BENCHMARK_DURATION_S, "payload": "tip",
        },
        "ur5": {
            "model": str(ur5_file),
            "trajectory": HalfCircle(center=(0.467, 0.109, 0.281), radius=0.15, plane="xz",
                                     duration_s=3.0),
            "q0": np.array([0.0, -1.2, 1.5, -1.8, -1.57, 0.0]), "duration_s": 4.0,
            "payload": "wrist_3_link",
        },
    }  # fmt: skip


def errors(found, robot, payload: str) -> dict:
    """Each estimate against the plant's true value (and whether it meets its floor)."""
    out = {}
    for pj in robot.passive_joints:
        true = {"stiffness": STIFFNESS_FACTOR * pj.stiffness, "damping": pj.damping,
                "rest_position": pj.rest_position}  # fmt: skip
        for quantity, value in true.items():
            e = found.estimate(f"{pj.name}.{quantity}")
            error = e.value - value
            relative = quantity != "rest_position"
            floor = FLOORS["rest_position_rad"] if not relative else FLOORS[quantity]
            measure = abs(error / value) if relative else abs(error)
            out[e.name] = {"true": value, "identified": e.value, "ci95": e.ci95,
                           "error": error, "relative_error": error / value if relative else None,
                           "within_floor": bool(measure <= floor)}  # fmt: skip
    e = found.estimate(f"{payload}.mass")
    true = MASS_FACTOR * e.nominal
    out[e.name] = {"true": true, "identified": e.value, "ci95": e.ci95, "error": e.value - true,
                   "relative_error": (e.value - true) / true,
                   "within_floor": bool(abs(e.value - true) / true <= FLOORS["mass"])}  # fmt: skip
    return out


def _scaled(inertia: pin.Inertia) -> pin.Inertia:
    """The payload as the plant has it (``--plant-scale mass:LINK``'s convention)."""
    return pin.Inertia(MASS_FACTOR * inertia.mass, inertia.lever, MASS_FACTOR * inertia.inertia)


def run_arm(name: str, arm: dict, workdir: Path, figure: Path | None = None) -> dict:
    """Steps 1-3 of the module docstring for one arm (``figure``: the excitation's fit
    plot)."""
    robot = load_robot(arm["model"], load_visuals=False)
    scale = ModelScale(stiffness=STIFFNESS_FACTOR, link_mass=((arm["payload"], MASS_FACTOR),))
    settings = MultiSegmentSettings(disturbance_observer=False)
    common = dict(start=Start(q0=arm["q0"]), run=RunOptions(duration_s=arm["duration_s"]),
                  settings=settings, noise=MeasurementNoise(**SENSOR))  # fmt: skip
    mismatched_plant = PlantSpec("mujoco", scale=scale)
    row: dict = {"model": Path(arm["model"]).name, "payload": arm["payload"]}
    nominal = track(arm["model"], arm["trajectory"], plant=PlantSpec("mujoco"), **common)
    mismatched = track(arm["model"], arm["trajectory"], plant=mismatched_plant, **common)
    record = workdir / f"{name}_track"
    mismatched.save(record)
    found = {"tracking run": identify(record, robot, masses=[arm["payload"]])}
    t0 = time.perf_counter()
    excitation = run_excitation(robot, arm["q0"], ExcitationSettings(), plant="mujoco",
                                plant_scale=scale, **NOISE)  # fmt: skip
    excitation.save(workdir / f"{name}_excitation")
    found["excitation"] = identify(workdir / f"{name}_excitation", robot, masses=[arm["payload"]])
    row["excitation"] = {
        "settings": excitation.meta["excitation"], "status": excitation.status,
        "max_abs_torque_Nm": [float(x) for x in np.abs(excitation.tau).max(axis=0)],
        "wall_s": time.perf_counter() - t0,
    }  # fmt: skip
    row["identification"] = {
        source: {"errors": errors(f, robot, arm["payload"]), "report": summary(f)}
        for source, f in found.items()
    }
    best = found["excitation"]
    if figure is not None:
        from predictive_control.viz.identification_plot import plot_identification_fit

        plot_identification_fit(best.series, figure, f"{name}: excitation on the mismatched plant")
    identified_file = write_identified_urdf(
        robot, workdir / f"{name}_identified.urdf", best.passive_joints(), best.link_inertias()
    )
    true_plant = PlantSpec("mujoco", robot_file=arm["model"], scale=scale)
    with_identified = track(identified_file, arm["trajectory"], plant=true_plant, **common)
    true_file = write_identified_urdf(
        robot, workdir / f"{name}_true.urdf", scaled_robot(robot, scale).passive_joints,
        {arm["payload"]: _scaled(link_inertia(robot, arm["payload"], "payload").inertia)},
    )  # fmt: skip
    with_true = track(true_file, arm["trajectory"], plant=true_plant, **common)
    runs = {"nominal": nominal, "mismatched": mismatched, "identified model": with_identified,
            "true model": with_true}  # fmt: skip
    row["tracking"] = {
        label: {"rms_error_m": r.rms_error(), "max_error_m": r.max_error(), "status": r.status}
        for label, r in runs.items()
    }
    ratio = with_identified.rms_error() / nominal.rms_error()
    row["tracking"]["ratio_identified_to_nominal"] = ratio
    rms = {label: r.rms_error() for label, r in runs.items()}
    row["tracking"]["ratio_mismatched_to_nominal"] = rms["mismatched"] / rms["nominal"]
    row["tracking"]["ratio_true_to_nominal"] = rms["true model"] / rms["nominal"]
    row["tracking"]["ratio_identified_to_true"] = rms["identified model"] / rms["true model"]
    row["tracking"]["within_floor"] = bool(ratio <= FLOORS["tracking_ratio"])
    return row


def _without_paths(value, workdir: Path):
    """``value`` with the temporary directory and the robots' directories cut from its
    strings (the document names files, not this machine's paths)."""
    if isinstance(value, dict):
        return {k: _without_paths(v, workdir) for k, v in value.items()}
    if isinstance(value, list):
        return [_without_paths(v, workdir) for v in value]
    if isinstance(value, str) and value.startswith("/"):
        path = Path(value)
        return str(path.relative_to(workdir)) if path.is_relative_to(workdir) else path.name
    return value


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--json", type=Path, help="write the figures here")
    parser.add_argument("--arm", choices=("3dof", "ur5"), action="append", help="(default both)")
    parser.add_argument("--figure", type=Path, help="the UR5 excitation's fit plot (PNG)")
    args = parser.parse_args()
    load_kernels()
    doc: dict = {
        "machine": machine_description(),
        "plant": {"engine": "mujoco", "stiffness_factor": STIFFNESS_FACTOR,
                  "payload_mass_factor": MASS_FACTOR, **NOISE},
        "controller": "vpc-multisegment, defaults, disturbance observer off",
        "floors": FLOORS,
        "arms": {},
    }  # fmt: skip
    with tempfile.TemporaryDirectory() as tmp:
        workdir = Path(tmp)
        for name, arm in arms(workdir).items():
            if args.arm and name not in args.arm:
                continue
            figure = args.figure if name == "ur5" else None
            row = _without_paths(run_arm(name, arm, workdir, figure), workdir)
            doc["arms"][name] = row
            t = row["tracking"]
            print(
                f"{name}: RMS nominal {1e3 * t['nominal']['rms_error_m']:.3f} mm, mismatched "
                f"{1e3 * t['mismatched']['rms_error_m']:.3f} mm "
                f"({t['ratio_mismatched_to_nominal']:.2f}x), identified model "
                f"{1e3 * t['identified model']['rms_error_m']:.3f} mm "
                f"({t['ratio_identified_to_nominal']:.3f}x), true model "
                f"{1e3 * t['true model']['rms_error_m']:.3f} mm (identified / true "
                f"{t['ratio_identified_to_true']:.3f})",
                flush=True,
            )
            for source, ident in row["identification"].items():
                for pname, e in ident["errors"].items():
                    rel = e["relative_error"]
                    shown = f"{100 * rel:+.3f} %" if rel is not None else f"{e['error']:+.2e} rad"
                    ok = "" if e["within_floor"] else "  (beyond the floor)"
                    print(f"  {source}: {pname} {e['identified']:.6g} (true {e['true']:.6g}, "
                          f"{shown}, 95 % CI +- {e['ci95']:.2g}){ok}")  # fmt: skip
    if args.json:
        write_json(args.json, doc)
        print(f"written: {args.json}")


if __name__ == "__main__":
    main()
