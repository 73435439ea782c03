"""ibmflow run: summary.json with diagnostics, cost and threads."""

import json
import os
from pathlib import Path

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


COUETTE = os.path.join(os.path.dirname(__file__), "..", "examples", "plane_couette.yaml")


def _couette(out, *extra):
    return main(["run", COUETTE, "--out", str(out), "--threads", "1", "--quiet",
                 "--set", "time.end=2e-6", *extra])


def _snapshot(folder):
    return {p.relative_to(folder): p.read_bytes() for p in sorted(folder.rglob("*"))
            if p.is_file() and p.name != ".ibmflow.lock"}


def test_a_second_run_into_a_folder_in_use_is_refused(tmp_path, capsys):
    from ibmflow.output.folder import lock_folder

    out = tmp_path / "busy"
    with lock_folder(out):  # another run holds the folder
        assert _couette(out) == 2
    err = capsys.readouterr().err
    assert f"{out} is in use by another run (pid " in err
    assert _snapshot(out) == {}  # nothing written
    assert _couette(out) == 0  # free again once the holder is done


def test_a_fresh_run_into_an_earlier_runs_folder_needs_overwrite(tmp_path, capsys):
    out = tmp_path / "old"
    assert _couette(out, "--set", "output.checkpoint={every: 5}") == 0
    before = _snapshot(out)
    assert any(str(p).startswith("checkpoints") for p in before)
    capsys.readouterr()
    assert _couette(out) == 2
    err = capsys.readouterr().err
    assert "holds an earlier run's outputs (checkpoints/, scene.json, summary.json)" in err
    assert "--overwrite" in err and f"--restart {out}" in err
    assert _snapshot(out) == before  # nothing touched
    (out / "notes.txt").write_text("mine")
    assert _couette(out, "--overwrite") == 0
    after = _snapshot(out)
    assert not any(str(p).startswith("checkpoints") for p in after)  # the old run's: cleared
    assert after[Path("notes.txt")] == b"mine"  # not a run's: kept


def test_a_full_disk_mid_run_is_a_clear_error_and_keeps_earlier_outputs(tmp_path, capsys,
                                                                       monkeypatch):
    """ENOSPC while the time series writes out a block: exit 4 with the path and the reason, no
    traceback; the checkpoint written before is intact and restartable."""
    import errno

    from ibmflow.output import checkpoint as ck
    from ibmflow.output.timeseries import TimeSeriesWriter

    out = tmp_path / "full"
    calls = {"n": 0}
    real = TimeSeriesWriter._append

    def append(self, lines):
        calls["n"] += 1
        if calls["n"] > 2:  # after the checkpoint of step 4 flushed the second block
            raise OSError(errno.ENOSPC, "No space left on device", str(self.path))
        real(self, lines)

    monkeypatch.setattr(TimeSeriesWriter, "_append", append)
    code = _couette(out, "--set", "output.checkpoint={every: 4}",
                    "--set", "output.diagnostics={every: 1, block: 3}")
    err = capsys.readouterr().err
    assert code == 4, err
    assert f"No space left on device: {out / 'timeseries.csv'}" in err and "Traceback" not in err
    assert ck.read_checkpoint(out / "checkpoints")[0]["step"] >= 4


def test_temporary_files_a_killed_run_left_are_removed(tmp_path):
    out = tmp_path / "killed"
    assert _couette(out, "--set", "output.checkpoint={every: 5}") == 0
    left = [out / ".summary.json.abc123.tmp", out / "checkpoints" / ".ckpt_000000010.h5.x1.tmp",
            out / ".timeseries.csv.q9.tmp"]
    for p in left:
        p.write_bytes(b"half")
    assert _couette(out, "--restart", str(out), "--set", "time.end=4e-6") == 0
    assert not any(p.exists() for p in left)


def test_version(capsys):
    import pytest

    from ibmflow import __version__

    with pytest.raises(SystemExit) as exc:
        main(["--version"])
    assert exc.value.code == 0 and capsys.readouterr().out.strip() == f"ibmflow {__version__}"


def test_progress_counts_from_where_this_run_started():
    """After a restart (here: 10 of 20 steps already done) the percentage, rate and ETA are
    those of this run, not of the steps before it."""
    import io

    from ibmflow.config.loader import load_scene
    from ibmflow.progress import ProgressPrinter
    from ibmflow.simulation import Simulation

    sim = Simulation(load_scene(COUETTE, ["time.steps=20", "time.end=null"]), 1)
    for _ in range(10):
        sim.step()
    out = io.StringIO()
    printer = ProgressPrinter(out, every=5)
    for _ in range(5):
        sim.step()
        printer(sim)
    line = out.getvalue().strip().splitlines()[-1]
    assert line.startswith("step      15") and "( 50.0 %)" in line and "steps/s" in line, line
    assert "ETA" in line and "n/a" not in line


def test_a_slow_first_step_says_kernels_are_compiling():
    import io
    import time

    from ibmflow.progress import ProgressPrinter

    out = io.StringIO()
    printer = ProgressPrinter(out)
    printer.arm()
    time.sleep(2.3)
    assert "compiling kernels" in out.getvalue()
    quick = io.StringIO()
    p2 = ProgressPrinter(quick)
    p2.arm()
    p2._timer.cancel()  # what the first progress call does
    time.sleep(2.3)
    assert quick.getvalue() == ""


def test_a_checkpoint_the_disk_cannot_hold_is_refused_before_it_is_written(tmp_path, capsys,
                                                                         monkeypatch):
    """HDF5 reports a full disk late, part of it only while closing the file (on a 600 kB tmpfs
    that left a renamed, unreadable checkpoint and a segfault at exit): the space is checked
    first, and the run ends with exit 4 and the bytes needed."""
    import shutil
    from collections import namedtuple

    usage = namedtuple("usage", "total used free")
    real = shutil.disk_usage
    monkeypatch.setattr(shutil, "disk_usage", lambda p: usage(*real(p)[:2], 20_000))
    out = tmp_path / "small"
    code = _couette(out, "--set", "output.checkpoint={every: 4}")
    err = capsys.readouterr().err
    assert code == 4 and "bytes needed, 20000 free" in err and "Traceback" not in err, err
    assert not (out / "checkpoints").exists() or not list((out / "checkpoints").glob("*.h5"))
