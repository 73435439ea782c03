"""Immersed-boundary schemes against published references, momentum exchange, stability at density
ratio 1, and the stages a scene assembles. Long resolution studies are marked ``slow``."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from ibmflow.config.loader import ConfigError, load_scene
from ibmflow.diagnostics.particle_references import (ZICK_HOMSY, hofmann_torque_ratio,
                                                     sangani_acrivos_drag)
from ibmflow.registry import REGISTRIES
from ibmflow.simulation import Simulation

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"
# every registered scheme, plugins included (each must run with its default parameters)
SCHEMES = REGISTRIES["forcing"].names()


def run(name: str, *sets: str, threads: int = 2) -> Simulation:
    sim = Simulation(load_scene(EXAMPLES / f"{name}.yaml", list(sets)), threads)
    sim.summary_ = sim.run()
    return sim


def reference(sim) -> dict:
    return sim.summary_["diagnostics"]["reference"]


def test_sangani_acrivos_series_matches_zick_homsy_table():
    # Sangani & Acrivos (1982) series against Zick & Homsy (1982) table 2, to the table's 3-4 digits
    for phi, k in ZICK_HOMSY.items():
        if phi <= 0.216:
            assert sangani_acrivos_drag(phi) == pytest.approx(k, rel=2e-3), phi


def test_hofmann_formula_values():
    # REFERENCES.md: T / (8 pi mu a^3 Omega) = 1.0042 at d/L = 0.2, 1.0347 at 0.4, 1.0703 at 0.5
    for dl, ref in ((0.2, 1.0042), (0.4, 1.0347), (0.5, 1.0703)):
        phi = np.pi / 6 * dl**3
        assert hofmann_torque_ratio(phi) == pytest.approx(ref, abs=1e-4)


# Zick & Homsy (1982): K = 2.810 at phi = 0.064; at 16 cells per diameter direct_forcing and
# ghost_cell within 3 %, volume_fraction within 5 % (the acceptance).
@pytest.mark.parametrize("kind,tol", [("volume_fraction", 0.05), ("direct_forcing", 0.03),
                                      ("ghost_cell", 0.03)])
def test_zick_homsy_16_cells_per_diameter(kind, tol):
    sim = run("zick_homsy", f"forcing.kind={kind}", "time.steady_tolerance=1e-4")
    ref = reference(sim)
    assert ref["cells_per_diameter"] == pytest.approx(15.88, abs=0.01)
    assert abs(ref["K"] / 2.810 - 1) < tol, ref
    # the drag balances the driving pressure gradient (momentum balance of the periodic box)
    assert ref["K_from_pressure_gradient"] == pytest.approx(ref["K_last_step"], rel=1e-6)
    assert ref["K"] == pytest.approx(ref["K_last_step"], rel=1e-3)  # the window is steady


@pytest.mark.slow
@pytest.mark.parametrize("kind", SCHEMES)
def test_zick_homsy_converges(kind):
    # Every scheme converges under refinement: error at 24 cells per diameter below that at 8
    errs = [reference(run("zick_homsy", f"forcing.kind={kind}", f"domain.cells={n}",
                          "time.steady_tolerance=1e-4"))["error"] for n in (16, 48)]
    assert errs[1] < 0.6 * errs[0], errs


@pytest.mark.slow
@pytest.mark.parametrize("kind,tol", [("volume_fraction", 0.05), ("direct_forcing", 0.03),
                                      ("ghost_cell", 0.03)])
def test_zick_homsy_phi_0125(kind, tol):
    # Zick & Homsy (1982): K = 4.292 at phi = 0.125 (d/L = 0.6204), 16 cells per diameter (26^3)
    sim = run("zick_homsy", f"forcing.kind={kind}", "domain.cells=26",
              "particles.groups.0.radius=0.31017", "time.steady_tolerance=1e-4")
    ref = reference(sim)
    assert ref["phi"] == pytest.approx(0.125, rel=1e-3)
    assert abs(ref["K"] / 4.292 - 1) < tol, ref


# Hofmann et al. (1999): torque on a sphere rotating in a cubic array, within 3 % at 16 cells per
# diameter (d/L = 0.4, 40^3)
def test_rotating_sphere_torque_direct_forcing():
    ref = reference(run("rotating_sphere"))
    assert ref["cells_per_diameter"] == pytest.approx(16.0)
    assert ref["error"] < 0.03, ref


@pytest.mark.slow
@pytest.mark.parametrize("kind", ["volume_fraction", "ghost_cell"])
def test_rotating_sphere_torque(kind):
    ref = reference(run("rotating_sphere", f"forcing.kind={kind}"))
    assert ref["error"] < 0.03, ref


# A free sphere at the centre of plane Couette flow rotates at omega = -shear/2 in the Stokes limit
# (Re_p = 0.003 here); within 2 % at 16 cells per diameter, every scheme.
@pytest.mark.slow
@pytest.mark.parametrize("kind", SCHEMES)
def test_couette_sphere_rotation(kind):
    ref = reference(run("couette_sphere", f"forcing.kind={kind}"))
    assert ref["particle_reynolds"] <= 0.1
    assert ref["error"] < 0.02, ref


def test_couette_sphere_rotation_8_cells_per_diameter():
    # the short version at 8 cells per diameter, direct forcing: within 2 % of -shear/2
    ref = reference(run("couette_sphere", "domain.cells=[32,32,48]"))
    assert ref["cells_per_diameter"] == pytest.approx(8.0)
    assert ref["error"] < 0.02, ref


def _couette_density(kind: str, ratio: float, steps: int):
    scene = load_scene(EXAMPLES / "couette_sphere.yaml", [
        f"forcing.kind={kind}", "domain.cells=[24,24,36]",
        f"particles.groups.0.items.0.density={ratio}", f"time.steps={steps}", "time.end=null",
        "time.steady_tolerance=null", "particles.groups.0.items.0.angular_velocity=[0,0.025,0]"])
    sim = Simulation(scene, 2)
    shear = 0.05
    worst = 0.0
    for _ in range(steps):
        sim.step()
        st = sim.particles
        worst = max(worst, float(np.max(np.abs(st.velocity[0]))) / 0.05 / 0.02 * 0.15,
                    abs(float(st.angular_velocity[0, 1]) / (0.5 * shear) - 1))
    return sim, worst


@pytest.mark.parametrize("kind", SCHEMES)
@pytest.mark.parametrize("ratio", [1.0, 1.05])
def test_neutrally_buoyant_sphere_stays_bounded_short(kind, ratio):
    # density ratio 1.0 and 1.05, where Uhlmann's (2005) explicit coupling is unstable: starting
    # from omega = -shear/2, the velocity error stays bounded at every step (translation below 2 %
    # of the wall speed, rotation within 15 % of -shear/2 at 6 cells per diameter)
    sim, worst = _couette_density(kind, ratio, 400)
    assert np.all(np.isfinite(sim.particles.velocity))
    assert worst < 0.15, worst


@pytest.mark.slow
@pytest.mark.parametrize("kind", SCHEMES)
@pytest.mark.parametrize("ratio", [1.0, 1.05])
def test_neutrally_buoyant_sphere_5000_steps(kind, ratio):
    sim, worst = _couette_density(kind, ratio, 5000)
    assert worst < 0.15, worst


def test_light_particle_without_virtual_mass_is_refused():
    # Uhlmann (2005): the explicit update is unstable below density ratio 1.2; with virtual_mass 0
    # a neutrally buoyant sphere is refused up front, naming the field and the limit
    with pytest.raises(ConfigError) as exc:
        load_scene(EXAMPLES / "couette_sphere.yaml", ["particles.groups.0.items.0.density=1.0",
                                                      "forcing.virtual_mass=0"])
    text = exc.value.format()
    assert "forcing.virtual_mass" in text and "1.2" in text


@pytest.mark.parametrize("kind", SCHEMES)
def test_momentum_exchange_every_step(kind):
    """Fluid momentum change of a step = the force the scheme put into the fluid = minus the force
    on the particle plus the change of the fluid momentum inside it, to round-off, in a periodic
    box with no driving (pressure and viscous terms sum to zero)."""
    scene = load_scene(EXAMPLES / "couette_sphere.yaml", [
        f"forcing.kind={kind}", "domain.cells=[16,16,16]", "domain.lengths=[1.25,1.25,1.25]",
        "domain.boundaries.z=periodic", "initial={kind: rest}", "time.steps=12", "time.end=null",
        "time.steady_tolerance=null", "particles.groups.0.items.0.velocity=[0.05,0.02,-0.01]",
        "particles.groups.0.items.0.angular_velocity=[0.1,0.2,0.3]",
        "particles.groups.0.items.0.position=[0.6,0.65,0.62]", "reference=null"])
    sim = Simulation(scene, 2)
    g = sim.grid
    dV = g.cell_volume
    for _ in range(12):
        before = np.array([g.interior(c).sum() for c in sim.fluid.velocity]) * dV * sim.rho
        sim.step()
        after = np.array([g.interior(c).sum() for c in sim.fluid.velocity]) * dV * sim.rho
        fluid_rate = (after - before) / sim.dt
        cp = sim.forcing
        inside = cp.inside_change[0][0] / sim.dt  # rho_f d/dt int u dV over the moving sphere
        scale = np.max(np.abs(cp.hydro_force)) + np.max(np.abs(fluid_rate))
        assert scale > 0
        np.testing.assert_allclose(fluid_rate, -(cp.hydro_force[0] - inside), rtol=0,
                                   atol=1e-10 * scale)


def test_stages_assembled_only_when_needed(monkeypatch):
    from ibmflow.forcing.coupling import ParticleCoupling

    # no particles: no forcing object, no hooks in the fluid solver
    sim = Simulation(load_scene(EXAMPLES / "square_duct.yaml", ["time.steps=3", "time.end=null"]), 1)
    assert sim.forcing is None and sim.dem is None
    assert sim.model.coupling is None
    sim.run()
    # fixed particles: forcing runs, the rigid-body update never does; geometry is built once
    calls = {"move": 0, "geometry": 0}
    monkeypatch.setattr(ParticleCoupling, "move",
                        lambda self, dt: calls.__setitem__("move", calls["move"] + 1))
    sim = Simulation(load_scene(EXAMPLES / "zick_homsy.yaml", ["time.steps=5", "time.end=null",
                                                               "domain.cells=16"]), 1)
    orig = sim.forcing.scheme.update_geometry

    def counted(*a):
        calls["geometry"] += 1
        return orig(*a)

    sim.forcing.scheme.update_geometry = counted
    sim.run()
    assert calls == {"move": 0, "geometry": 1}
    assert np.any(sim.forcing.hydro_force != 0)
    # free particle: the update runs every step
    sim = Simulation(load_scene(EXAMPLES / "couette_sphere.yaml", [
        "time.steps=4", "time.end=null", "domain.cells=[10,10,16]"]), 1)
    sim.run()
    assert calls["move"] == 4


def test_duct_lift_lateral_fixed_sphere():
    # seed ch. 5: the sphere keeps its cross-section position (lateral velocity zero every step),
    # moves along the flow and rotates; the lateral force is reported as a windowed mean
    sim = run("duct_lift", "domain.cells=[40,40,40]", "time.end=1e-6")
    st = sim.particles
    assert st.position[0, 1] == 5e-6 and st.position[0, 2] == 7.5e-6
    assert np.all(st.velocity[0, 1:] == 0.0)
    ref = reference(sim)
    assert 0.5 < ref["velocity_along_flow_over_u_max"] < 1.0  # below the centreline velocity
    assert np.isfinite(ref["lift_z"]) and np.isfinite(ref["f_L_z"]) and ref["window"]["steps"] > 10
    assert ref["reynolds_max"] == pytest.approx(20.0, rel=1e-3)  # rho u_max D_h / mu, seed eq. 5
