"""The peers' chain scaling study (benchmarks/scaling_study.py): ratios and the figure."""

from __future__ import annotations

import importlib.util
import json
from pathlib import Path
from types import SimpleNamespace

import pytest

SCRIPT = Path(__file__).resolve().parents[1] / "benchmarks" / "scaling_study.py"
MIN_PNG_BYTES = 10_000
"""A drawn three-panel figure of 1650 x 506 pixels is tens of kB; an empty canvas ~5 kB."""


@pytest.fixture(scope="module")
def study():
    spec = importlib.util.spec_from_file_location("scaling_study", SCRIPT)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def _case(status, rms_m, t_means_s, key="t_opt_mean_s"):
    return SimpleNamespace(
        first={"status": status, "rms_error_m": rms_m}, runs=[{key: t} for t in t_means_s]
    )


def test_ratios_are_medians_of_the_per_repeat_ratios(study):
    """ours / peer is the median of the ratios within each repeat (here 0.5, 2, 3 -> 2),
    not the ratio of the medians (2 / 2 = 1); a run that is not ok gives no ratios."""
    ours = _case("ok", 1e-3, [1.0, 2.0, 9.0])
    peer = _case("ok", 4e-3, [2.0, 1.0, 3.0])
    out = study.ratios(ours, peer, "crocoddyl", {"t_opt_to_crocoddyl_wall": "t_opt_mean_s"})
    assert out["t_opt_to_crocoddyl_wall"] == 2.0
    assert out["t_opt_to_crocoddyl_wall_range"] == [0.5, 3.0]
    assert out["rms_ours_to_crocoddyl"] == 0.25
    assert study.ratios(ours, _case("diverged", 1.0, [1, 1, 1]), "crocoddyl", {}) == {}


def _rows(peer, failed_f, own_key):
    """A synthetic study: the 3DoF arm and chains f = 2..4, the peer's f = failed_f run
    not ok (so ours has no ratios there)."""
    rows = []
    for robot, f in (("3dof", 3), ("chain f=2", 2), ("chain f=3", 3), ("chain f=4", 4)):
        ok = robot == "3dof" or f != failed_f
        base = {"robot": robot, "f": f, "max_error_m": 0.0}
        rows.append({**base, "kind": peer, "status": "ok" if ok else "diverged",
                     "rms_error_m": 1e-3 * f, "t_opt_mean_s": 1e-3 * f,
                     own_key: 0.8e-3 * f})  # fmt: skip
        ratios = {f"t_opt_to_{peer}_wall": 0.5, f"t_opt_to_{peer}_wall_range": [0.4, 0.6]}
        rows.append({**base, "kind": "ours", "status": "ok", "rms_error_m": 1e-4 * f,
                     "t_opt_mean_s": 0.5e-3 * f, "ratios": ratios if ok else {}})  # fmt: skip
    return rows


def test_figure_from_two_recorded_studies_leaves_failed_runs_out(study, tmp_path):
    """The figure is drawn from the JSONs alone (neither peer imported); a chain whose
    peer run is not ok is absent from the peer's series and from the ratios, and named."""
    pytest.importorskip("matplotlib")
    acados = _rows("acados", failed_f=None, own_key="acados_time_tot_mean_s")
    crocoddyl = _rows("crocoddyl", failed_f=3, own_key="crocoddyl_fddp_mean_s")
    paths = []
    for name, rows in (("acados", acados), ("crocoddyl", crocoddyl)):
        paths.append(tmp_path / f"{name}.json")
        paths[-1].write_text(json.dumps({"scaling": rows}))
    f, rms, note = study.series(crocoddyl, "crocoddyl", "rms_error_m")
    assert (f, note) == ([2, 4], " (left out: f = 3 (diverged))")
    assert rms == [2e-3, 4e-3]
    assert study.ratio_series(crocoddyl, "t_opt_to_crocoddyl_wall")[0] == [2, 4]
    assert study.series(acados, "acados", "rms_error_m")[0] == [2, 3, 4]
    png = tmp_path / "scaling_peers.png"
    assert study.main([str(p) for p in paths] + ["--plot", str(png)]) == 0
    assert png.stat().st_size > MIN_PNG_BYTES


def test_a_json_without_scaling_rows_is_a_clear_error(study, tmp_path, capsys):
    """A JSON recorded without the scaling study exits 2 naming the file, no traceback."""
    path = tmp_path / "table_only.json"
    path.write_text(json.dumps({"table": []}))
    assert study.main([str(path), "--plot", str(tmp_path / "x.png")]) == 2
    assert "table_only.json: no scaling rows" in capsys.readouterr().err
