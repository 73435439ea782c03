"""What a scene does not ask for costs nothing: no rerun, no matplotlib, no output files."""

import json
import subprocess
import sys

PROBE = """
import json, sys
from ibmflow.cli import main
code = main(sys.argv[1:])
print(json.dumps({"code": code, "modules": sorted(m for m in sys.modules
                  if m.split(".")[0] in ("rerun", "matplotlib"))}))
"""


def run_probe(*args):
    done = subprocess.run([sys.executable, "-c", PROBE, *args], capture_output=True, text=True,
                          timeout=120)
    assert done.returncode == 0, done.stderr
    return json.loads(done.stdout.strip().splitlines()[-1])


def test_no_output_section_imports_neither_rerun_nor_matplotlib(tmp_path, example):
    out = tmp_path / "tgv"
    res = run_probe("run", example("taylor_green.yaml"), "--set", "domain.cells=[16,16,2]",
                    "--set", "time.steps=3", "--threads", "1", "--quiet", "--out", str(out))
    assert res == {"code": 0, "modules": []}
    # and writes nothing else (the lock that keeps other runs out of the folder aside)
    assert sorted(p.name for p in out.iterdir()) == [".ibmflow.lock", "scene.json", "summary.json"]


def test_the_probe_sees_an_import(tmp_path):
    """The same probe reports matplotlib once a command needs it (so the test above can fail)."""
    import pytest

    pytest.importorskip("matplotlib")
    res = run_probe("plot", str(tmp_path))
    assert res["code"] == 1 and "matplotlib" in res["modules"] and "rerun" not in res["modules"]


def test_rerun_output_without_rerun_installed(tmp_path, example, monkeypatch, capsys):
    from ibmflow.cli import main

    monkeypatch.setitem(sys.modules, "rerun", None)  # import rerun raises ImportError
    code = main(["run", example("taylor_green.yaml"), "--set", "domain.cells=[16,16,2]",
                 "--set", "time.steps=3", "--threads", "1", "--quiet", "--out", str(tmp_path),
                 "--rerun", str(tmp_path / "x.rrd")])
    assert code == 2
    assert "pip install 'ibmflow[viz]'" in capsys.readouterr().err
