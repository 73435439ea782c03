"""Interaction plugins: discovered from an entry point, validated, run in the compiled DEM loop;
a broken plugin warns with its name and the rest keeps working."""

import math
import warnings

import numpy as np
import pytest
from pydantic import ValidationError

from ibmflow.dem import DemSolver
from ibmflow.interactions.spring_dashpot import SpringDashpot
from ibmflow.particles import ParticleState
from ibmflow.registry import REGISTRIES

PLUGIN = '''
from typing import Literal
from ibmflow.config.base import Model, Stiffness
from ibmflow.interactions.base import Interaction
from ibmflow.interactions.spring_dashpot import SpringDashpot, spring_dashpot_pair


class Copycat(Interaction):
    """The built-in spring-dashpot under another name: the plugin path must give the same numbers."""
    Params = SpringDashpot.Params.__class__(
        "Params", (SpringDashpot.Params,), {"__annotations__": {"kind": Literal["copycat"]},
                                            "kind": "copycat"})
    pair = spring_dashpot_pair
    history_size = 3
    pack = staticmethod(SpringDashpot.pack)
    max_dt = staticmethod(SpringDashpot.max_dt)
'''

R, RHO = 0.5e-6, 2500.0


@pytest.fixture
def fake_plugins(tmp_path, monkeypatch):
    monkeypatch.delenv("IBMFLOW_DISABLE_PLUGIN_AUTOLOAD", raising=False)
    monkeypatch.syspath_prepend(str(tmp_path))
    (tmp_path / "fake_interaction_plugin.py").write_text(PLUGIN)
    dist = tmp_path / "fake_interaction_plugin-0.1.dist-info"
    dist.mkdir()
    (dist / "METADATA").write_text("Metadata-Version: 2.1\nName: fake-interaction-plugin\nVersion: 0.1\n")
    (dist / "entry_points.txt").write_text(
        "[ibmflow.interactions]\ncopycat = fake_interaction_plugin:Copycat\n"
        "shattered = fake_interaction_plugin_missing:Nothing\n")
    reg = REGISTRIES["interactions"]
    reg.refresh()
    yield reg
    reg.refresh()


def collide(params, offset=0.2e-6):
    s = ParticleState(np.array([[2e-6 - R - 1e-11, 2e-6, 2e-6], [2e-6 + R + 1e-11, 2e-6 + offset, 2e-6]]),
                      np.array([[5e-4, 0, 0], [-5e-4, 0, 0]]), np.zeros((2, 3)), [R, R],
                      [RHO, RHO], [0, 0])
    dem = DemSolver(s, [params], [4e-6] * 3, [True] * 3)
    for _ in range(20):
        dem.advance(dem.contact_time() / 4)
    return s


def test_plugin_discovered_and_broken_one_warns(fake_plugins):
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        names = fake_plugins.names()
    assert "copycat" in names and "spring_dashpot" in names
    assert any("shattered" in str(w.message) and "failed to load" in str(w.message) for w in caught)
    entry = fake_plugins.entries()["copycat"]
    assert entry.origin.startswith("plugin fake-interaction-plugin")
    cls = fake_plugins.get("copycat")
    with pytest.raises(ValidationError, match="restitution"):
        cls.Params(normal_stiffness=1.0, restitution=2.0)
    # same numbers through the plugin path as through the built-in (bitwise)
    args = dict(normal_stiffness=1.0, restitution=0.8, friction=0.3)
    a = collide(cls.Params(**args))
    b = collide(SpringDashpot.Params(**args))
    assert np.array_equal(a.velocity, b.velocity) and np.array_equal(a.angular_velocity, b.angular_velocity)


def test_installed_hertz_plugin():
    pytest.importorskip("ibmflow_hertz")
    reg = REGISTRIES["interactions"]
    if "hertz_mindlin" not in reg:
        pytest.skip("plugin autoload disabled")
    cls = reg.get("hertz_mindlin")
    p = cls.Params(youngs_modulus="1e6", restitution=0.9, friction=0.3, impact_velocity=1e-3)
    s = collide(p, offset=0.0)
    e = (s.velocity[1, 0] - s.velocity[0, 0]) / 1e-3
    # the Tsuji damping recovers e approximately for Hertz contacts (a few %, Antypov & Elliott 2011)
    assert e == pytest.approx(0.9, rel=0.05)
    assert np.allclose(s.velocity.sum(0), 0.0, atol=1e-18)  # momentum conserved


def test_ci_installs_the_example_plugin():
    # README's test command and .ci/run's are the same, and both install plugins/ibmflow-hertz
    import re
    from pathlib import Path

    root = Path(__file__).resolve().parent.parent
    readme = re.findall(r"^pip install -e .*pytest.*$", (root / "README.md").read_text(), re.M)
    ci = [line for line in (root / ".ci" / "run").read_text().splitlines() if "pytest" in line]
    assert len(readme) == 1 and ci == readme
    assert "-e plugins/ibmflow-hertz" in readme[0]
    assert (root / "plugins" / "ibmflow-hertz" / "pyproject.toml").exists()
