"""ibmflow run: summary.json with diagnostics, cost and threads."""

import json

from ibmflow.cli import main


def test_run_writes_summary(tmp_path, example, capsys):
    out = tmp_path / "couette"
    code = main(["run", example("plane_couette.yaml"), "--out", str(out), "--threads", "1",
                 "--set", "time.end=2e-6", "--progress", "5"])
    assert code == 0
    summary = json.loads((out / "summary.json").read_text())
    assert summary["threads"] == 1 and summary["ncells"] == 4 * 4 * 16
    assert summary["steps"] > 1 and summary["ns_per_cell_step"] > 0
    assert summary["diagnostics"]["reference"]["kind"] == "plane_couette"
    assert json.loads((out / "scene.json").read_text())["name"] == "plane_couette"
    streams = capsys.readouterr()
    assert "step" in streams.err and "ETA" in streams.err  # progress display
    assert "reference plane_couette" in streams.out


def test_run_invalid_scene_exits_2(tmp_path, example, capsys):
    assert main(["run", example("plane_couette.yaml"), "--set", "fluid.viscosity=-1",
                 "--out", str(tmp_path)]) == 2
    assert "fluid.viscosity" in capsys.readouterr().err
