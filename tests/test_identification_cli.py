"""``predictive-control identify`` and the identified robot file.

The command reads a result's own model, prints the table and writes the JSON, the fit plot
and a URDF that ``load_robot`` reads back with the identified values; bad input is one
line and the class's exit code. One slow test runs the whole issue-24 loop on the MuJoCo
plant with model error and noise: excite, identify, write, track.
"""

from __future__ import annotations

import json
import warnings
from pathlib import Path

import pytest

from predictive_control import (
    MeasurementNoise,
    MultiSegmentSettings,
    PassiveJoint,
    PlantSpec,
    RunOptions,
    Start,
    load_robot,
    track,
)
from predictive_control.cli import main
from predictive_control.errors import RecordError, UnsupportedModelError
from predictive_control.experiments.benchmark_arms import load_benchmark
from predictive_control.identification import write_identified_urdf
from predictive_control.identification.excitation import ExcitationSettings, run_excitation
from predictive_control.model.model_error import ModelScale
from predictive_control.model.physical_parameters import link_inertia

FIXTURES = Path(__file__).parent / "fixtures"
EXACT_TOL = 1e-9
"""An exact record's estimates (see tests/test_identification.py)."""


@pytest.fixture(scope="module")
def result_dir(tmp_path_factory):
    """A saved 2 s excitation of the 3DoF arm on a plant with A3 20 % softer and the tip
    20 % heavier (no noise: the record holds the plant's q'')."""
    robot = load_robot("planar_3dof", load_visuals=False)
    scale = ModelScale(stiffness=0.8, link_mass=(("tip", 1.2),))
    result = run_excitation(
        robot, load_benchmark("3dof").q0, ExcitationSettings(duration_s=2.0, ramp_s=0.3),
        plant_scale=scale,
    )  # fmt: skip
    out = tmp_path_factory.mktemp("excitation")
    result.save(out)
    return out


def one_error_line(err: str) -> str:
    lines = [line for line in err.splitlines() if line.strip()]
    assert len(lines) == 1 and "Traceback" not in err, err
    assert lines[0].startswith("predictive-control: error: ")
    return lines[0]


def test_identify_writes_the_table_json_plot_and_robot_file(result_dir, tmp_path, capsys):
    """identify RESULT --mass tip: exit 0; the JSON, the PNG and a URDF with k = 8,
    c = 2 and a 12 kg tip that load_robot reads back."""
    out_json, out_png, out_urdf = tmp_path / "id.json", tmp_path / "fit.png", tmp_path / "id.urdf"
    code = main(["identify", str(result_dir), "--mass", "tip", "--json", str(out_json),
                 "--plot", str(out_png), "--write-urdf", str(out_urdf)])  # fmt: skip
    out, _ = capsys.readouterr()
    assert code == 0
    assert "A3.stiffness" in out and "tip.mass" in out
    doc = json.loads(out_json.read_text())
    values = {e["name"]: e["value"] for e in doc["estimates"]}
    assert values["A3.stiffness"] == pytest.approx(8.0, rel=EXACT_TOL)
    assert out_png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    back = load_robot(str(out_urdf), load_visuals=False)
    (pj,) = back.passive_joints
    assert (pj.stiffness, pj.damping) == pytest.approx((8.0, 2.0), rel=EXACT_TOL)
    assert link_inertia(back, "tip", "test").inertia.mass == pytest.approx(12.0, rel=EXACT_TOL)


def test_written_file_keeps_its_content_and_agrees_with_its_gazebo_spring(tmp_path):
    """Writing into a file with a Gazebo spring updates it too (the two forms agree), and
    the comment before <robot> and every other element are kept."""
    robot = load_robot(str(FIXTURES / "gazebo_spring.urdf"), load_visuals=False)
    out = write_identified_urdf(robot, tmp_path / "out.urdf", [PassiveJoint("A3", 7.5, 1.5, 0.1)])
    text = out.read_text()
    assert "<!-- Expected: A3 passive" in text
    assert "<springStiffness>7.5</springStiffness>" in text
    back = load_robot(str(out), load_visuals=False)
    assert back.passive_joints == (PassiveJoint("A3", 7.5, 1.5, 0.1),)
    assert back.model.nv == robot.model.nv and len(back.model.frames) == len(robot.model.frames)


def test_springs_given_on_the_command_line_are_written_into_the_file(tmp_path):
    """A UR5 whose wrist springs came from --passive: the written file declares them, so
    the file alone loads them."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        robot = load_robot("ur5", passive=[PassiveJoint("wrist_1_joint", 20.0, 1.0, -1.8)],
                           load_visuals=False)  # fmt: skip
        out = write_identified_urdf(robot, tmp_path / "ur5.urdf",
                                    [PassiveJoint("wrist_1_joint", 16.0, 0.9, -1.79)])  # fmt: skip
        back = load_robot(str(out), load_visuals=False)
    assert [(p.name, p.stiffness, p.damping, p.rest_position) for p in back.passive_joints] == [
        ("wrist_1_joint", 16.0, 0.9, -1.79)
    ]


def test_mjcf_robot_cannot_be_written_as_urdf(tmp_path):
    """A robot from MJCF: refused with what to do instead."""
    robot = load_robot("planar_3dof_mjcf", load_visuals=False)
    with pytest.raises(UnsupportedModelError, match="URDF only"):
        write_identified_urdf(robot, tmp_path / "x.urdf", robot.passive_joints)


@pytest.mark.parametrize(
    ("argv", "code", "needle"),
    [
        (["identify"], RecordError.exit_code, "no record given"),
        (["identify", "{tmp}/nothing"], RecordError.exit_code, "no such record"),
        (["identify", "{tmp}/log.csv.npz"], RecordError.exit_code, "is not a track result"),
        (["identify", "{tmp}/log.csv"], RecordError.exit_code, "a CSV log names no robot"),
        (["identify", "--excite", "--robot", "planar_3dof"], 5, "needs --robot and --out"),
        (["identify", "{result}", "--smoothing", "-1"], 5, "--smoothing"),
        (["identify", "{result}", "--joints", "A1"], 3, "joint 'A1'"),
        (["identify", "{result}", "--mass", "nolink"], 3, "no such link"),
    ],
)
def test_bad_input_is_one_line_and_the_exit_code(result_dir, tmp_path, capsys, argv, code, needle):
    """Every refusal: one line on stderr naming what is wrong, the class's exit code."""
    (tmp_path / "log.csv").write_text("t [s]\n0\n")
    (tmp_path / "log.csv.npz").mkdir()  # a directory without result.npz
    args = [a.format(tmp=tmp_path, result=result_dir) for a in argv]
    got = main(args)
    _, err = capsys.readouterr()
    assert got == code
    assert needle in one_error_line(err)


def test_unexcited_record_exits_12_naming_the_parameter(tmp_path, capsys):
    """A CSV log of an arm at rest: exit 12, the damping named."""
    q0 = load_benchmark("3dof").q0
    rows = [f"{k * 1e-3},{q0[0]},{q0[1]},{q0[2]},0,0,0,0,0" for k in range(300)]
    header = ("t [s],q_A1 [rad],q_A2 [rad],q_A3 [rad],v_A1 [rad/s],v_A2 [rad/s],v_A3 [rad/s],"
              "tau_A1 [N m],tau_A2 [N m]")  # fmt: skip
    log = tmp_path / "rest.csv"
    log.write_text(header + "\n" + "\n".join(rows) + "\n")
    got = main(["identify", str(log), "--robot", "planar_3dof"])
    _, err = capsys.readouterr()
    assert got == 12
    line = one_error_line(err)
    assert "the motion does not excite" in line and "A3.damping" in line


@pytest.mark.slow
def test_ur5_excite_identify_and_track_on_the_mismatched_mujoco_plant(tmp_path, capsys):
    """Issue 24's loop on the UR5 (gravity, two passive wrists) with MuJoCo, springs -20 %,
    last link +20 %, encoder noise: the excitation's estimates meet the floors (k 2 %,
    c 10 %, q_rest 5e-3 rad, mass 5 %) and tracking with the written robot file on that
    plant is within 1.1x of the nominal run's RMS."""
    pytest.importorskip("mujoco")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        springs = [
            PassiveJoint("wrist_1_joint", 20.0, 1.0, -1.8),
            PassiveJoint("wrist_2_joint", 10.0, 0.5, -1.57),
        ]
        ur5 = load_robot("ur5", passive=springs)
    model = write_identified_urdf(ur5, tmp_path / "ur5_springs.urdf", ur5.passive_joints)
    plant = "--plant mujoco --plant-scale stiffness=0.8 --plant-scale mass:wrist_3_link=1.2"
    plant += " --noise-q 1e-4 --noise-v 1e-2"
    q0 = "0,-1.2,1.5,-1.8,-1.57,0"
    argv = ["identify", "--excite", "--robot", str(model), "--q0", q0, *plant.split()]
    argv += ["--out", str(tmp_path / "excite"), "--mass", "wrist_3_link", "--quiet"]
    argv += ["--json", str(tmp_path / "id.json"), "--write-urdf", str(tmp_path / "id.urdf")]
    code = main(argv)
    capsys.readouterr()
    assert code == 0
    values = {
        e["name"]: e["value"] for e in json.loads((tmp_path / "id.json").read_text())["estimates"]
    }
    for joint, k, c, rest in (
        ("wrist_1_joint", 16.0, 1.0, -1.8),
        ("wrist_2_joint", 8.0, 0.5, -1.57),
    ):
        assert abs(values[f"{joint}.stiffness"] / k - 1) < 0.02
        assert abs(values[f"{joint}.damping"] / c - 1) < 0.10
        assert abs(values[f"{joint}.rest_position"] - rest) < 5e-3
    mass = 1.2 * link_inertia(ur5, "wrist_3_link", "test").inertia.mass
    assert abs(values["wrist_3_link.mass"] / mass - 1) < 0.05
    from predictive_control import HalfCircle

    path = HalfCircle(center=(0.467, 0.109, 0.281), radius=0.15, plane="xz", duration_s=3.0)
    common = dict(start=Start(q0=(0.0, -1.2, 1.5, -1.8, -1.57, 0.0)),
                  run=RunOptions(duration_s=4.0),
                  settings=MultiSegmentSettings(disturbance_observer=False),
                  noise=MeasurementNoise(q_std_rad=1e-4, v_std_rad_s=1e-2))  # fmt: skip
    nominal = track(str(model), path, plant="mujoco", **common)
    scale = ModelScale(stiffness=0.8, link_mass=(("wrist_3_link", 1.2),))
    true_plant = PlantSpec("mujoco", robot_file=str(model), scale=scale)
    identified = track(str(tmp_path / "id.urdf"), path, plant=true_plant, **common)
    assert identified.rms_error() <= 1.1 * nominal.rms_error()


def test_fit_plot_goes_beside_the_record_by_default(result_dir, capsys):
    """Without --plot the fit plot is written into the result directory (--no-plot: not)."""
    plot = result_dir / "identification_fit.png"
    assert main(["identify", str(result_dir), "--no-plot"]) == 0
    assert not plot.exists()
    assert main(["identify", str(result_dir)]) == 0
    capsys.readouterr()
    assert plot.read_bytes()[:4] == b"\x89PNG"
