"""Registry: built-ins, entry-point plugins from a fake installed distribution, broken plugins."""

import textwrap
import warnings

import pytest

from ibmflow.cli import main
from ibmflow.config.loader import ConfigError, load_scene
from ibmflow.registry import REGISTRIES, Registry

PLUGIN = '''
from typing import Literal
from ibmflow.config.base import Model, Velocity


class Swirl:
    """A plugin initial condition: solid-body swirl about z."""

    class Params(Model):
        kind: Literal["swirl"] = "swirl"
        speed: Velocity = 1.0

    @staticmethod
    def check(params, scene):
        return []

    @staticmethod
    def velocity(params, grid, nu, t):
        import numpy as np
        return tuple(np.zeros(grid.shape) for _ in range(3))
'''


def fake_distribution(tmp_path, group, entries, module_text):
    (tmp_path / "fake_ibmflow_plugin.py").write_text(module_text)
    dist = tmp_path / "fake_ibmflow_plugin-0.1.dist-info"
    dist.mkdir()
    (dist / "METADATA").write_text("Metadata-Version: 2.1\nName: fake-ibmflow-plugin\nVersion: 0.1\n")
    lines = "\n".join(f"{k} = {v}" for k, v in entries.items())
    (dist / "entry_points.txt").write_text(f"[{group}]\n{lines}\n")


@pytest.fixture
def plugin_registry(tmp_path, monkeypatch):
    monkeypatch.delenv("IBMFLOW_DISABLE_PLUGIN_AUTOLOAD", raising=False)
    monkeypatch.syspath_prepend(str(tmp_path))
    fake_distribution(tmp_path, "ibmflow.test", {
        "swirl": "fake_ibmflow_plugin:Swirl",
        "broken": "fake_ibmflow_plugin_missing:Nothing",
        "rest": "fake_ibmflow_plugin:Swirl",
    }, PLUGIN)
    reg = Registry("test", "ibmflow.test")

    @reg.register("rest")
    class Rest:
        from typing import Literal as _L

        from ibmflow.config.base import Model as _M

        class Params(_M):
            kind: "_L['rest']" = "rest"

    return reg


def test_plugin_discovered_and_broken_one_warns(plugin_registry):
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        names = plugin_registry.names()
    assert "swirl" in names and "rest" in names and "broken" not in names
    messages = [str(w.message) for w in caught]
    assert any("'broken'" in m and "failed to load" in m for m in messages), messages
    assert any("'rest'" in m and "reuses" in m for m in messages), messages
    assert "fake-ibmflow-plugin" in plugin_registry.entries()["swirl"].origin
    assert plugin_registry.entries()["rest"].origin == "built-in"


def test_plugin_params_validated_in_scene(tmp_path, monkeypatch):
    monkeypatch.delenv("IBMFLOW_DISABLE_PLUGIN_AUTOLOAD", raising=False)
    monkeypatch.syspath_prepend(str(tmp_path))
    fake_distribution(tmp_path, "ibmflow.forcing", {}, PLUGIN)
    reg = REGISTRIES["initial"]
    monkeypatch.setattr(reg, "group", "ibmflow.test_initial")
    fake_dir = tmp_path / "fake_ibmflow_plugin-0.1.dist-info"
    (fake_dir / "entry_points.txt").write_text("[ibmflow.test_initial]\nswirl = fake_ibmflow_plugin:Swirl\n")
    reg.refresh()
    try:
        base = {"domain": {"lengths": [1, 1, 1], "cells": [4, 4, 4]},
                "fluid": {"density": 1, "viscosity": 1}, "time": {"steps": 1}}
        scene = load_scene({**base, "initial": {"kind": "swirl", "speed": "2 mm/s"}})
        assert scene.initial.speed == pytest.approx(2e-3)
        with pytest.raises(ConfigError) as info:
            load_scene({**base, "initial": {"kind": "swirl", "speed": "fast"}})
        assert info.value.errors[0][0] == "initial.speed"
    finally:
        monkeypatch.undo()
        reg.refresh()


def test_unknown_kind_lists_registered():
    base = {"domain": {"lengths": [1, 1, 1], "cells": [4, 4, 4]},
            "fluid": {"density": 1, "viscosity": 1}, "time": {"steps": 1}}
    with pytest.raises(ConfigError) as info:
        load_scene({**base, "initial": {"kind": "vortex_ring"}})
    loc, msg = info.value.errors[0]
    assert loc == "initial" and "taylor_green" in msg


def test_contract_enforced():
    reg = Registry("test")
    with pytest.raises(TypeError, match="Params"):
        reg.register("bad")(type("Bad", (), {}))


def test_plugins_command(capsys):
    assert main(["plugins"]) == 0
    out = capsys.readouterr().out
    assert "forcing (entry-point group ibmflow.forcing)" in out and "taylor_green" in out
