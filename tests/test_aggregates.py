"""The aggregate particle group: a dry packing cut to a sphere, hollowed, placed; its sources,
its overlap tolerance and its refusals. Packings are written here with h5py, no DEM run."""

import json
import math
import os

import h5py
import numpy as np
import pytest
from pydantic import ValidationError

from ibmflow.config.loader import ConfigError, load_scene
from ibmflow.config.particles import ParticlesConfig, aggregate_report, describe_aggregates
from ibmflow.config.placement import build_particles
from ibmflow.particles.aggregate import random_rotation

R = 0.5e-6
BOX = [12e-6, 12e-6, 12e-6]
ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def lattice(n=10, spacing=1.1e-6, jitter=0.0, seed=0):
    """Simple cubic centres, n per axis, from spacing/2, jittered uniformly by +-jitter."""
    idx = np.array(list(np.ndindex(n, n, n)), float)
    pos = (idx + 0.5) * spacing
    if jitter:
        pos += np.random.default_rng(seed).uniform(-jitter, jitter, pos.shape)
    return pos


def write_h5(path, pos, rad, under="", **attrs):
    with h5py.File(path, "w") as f:
        f.create_dataset(f"{under}position", data=pos)
        f.create_dataset(f"{under}radius", data=rad)
        f.attrs.update(attrs)
    return str(path)


def group(packing, **kw):
    return {"kind": "aggregate", "packing": packing, "density": 2500.0, **kw}


def build(*groups, box=BOX, periodic=(False, False, False)):
    return build_particles(ParticlesConfig(groups=list(groups)), box, periodic)


def rows(a):
    """Rows of a (n, 3) array in a fixed order, for comparing sets of centres."""
    a = np.round(np.asarray(a) / 1e-12) * 1e-12
    return a[np.lexsort(a.T[::-1])]


@pytest.fixture
def jittered(tmp_path):
    pos = lattice(jitter=0.04e-6)
    return pos, write_h5(tmp_path / "pk.h5", pos, R)


@pytest.mark.parametrize("mode", ["centre", "whole"])
def test_cut_and_hollow_match_a_direct_selection(jittered, mode):
    pos, path = jittered
    c, where = np.array([5.3e-6, 5.6e-6, 5.4e-6]), np.array([6e-6, 6e-6, 6e-6])
    dist = np.linalg.norm(pos - c, axis=1)
    for inner in (None, 3e-6):
        g = group(path, outer_diameter=6e-6, centre=c.tolist(), cut=mode)
        if inner:
            g["inner_diameter"] = inner
        s = build(g)
        if mode == "centre":
            keep = dist <= 3e-6
            if inner:
                keep &= dist >= inner / 2
        else:
            keep = dist + R <= 3e-6
            if inner:
                keep &= dist - R >= inner / 2
        assert 20 < keep.sum() < len(pos)
        assert len(s) == keep.sum()
        assert np.allclose(rows(s.position - where + c), rows(pos[keep]), atol=1e-15)
        rep = aggregate_report(ParticlesConfig(groups=[g]))[0]
        assert rep["count"] == keep.sum()
        assert rep["solid_fraction"] == pytest.approx(keep.sum() * R**3 / 3e-6**3, rel=1e-12)
        assert rep["contacts"] == 0 and rep["max_overlap"] == 0.0
    # the default centre is the packing's centre of mass (equal spheres: the mean)
    rep = aggregate_report(ParticlesConfig(groups=[group(path, outer_diameter=6e-6)]))[0]
    assert np.allclose(rep["centre"], pos.mean(axis=0), rtol=1e-12)


def test_placement_translation_and_seeded_rotation(jittered):
    pos, path = jittered
    c = pos.mean(axis=0)
    keep = np.linalg.norm(pos - c, axis=1) <= 2.5e-6
    at = np.array([3.0e-6, 4.0e-6, 8.5e-6])
    s = build(group(path, outer_diameter=5e-6, position=at.tolist()))
    assert np.allclose(rows(s.position - at), rows(pos[keep] - c), atol=1e-15)
    assert np.all(s.density == 2500.0)
    turned = [build(group(path, outer_diameter=5e-6, position=at.tolist(), rotation="random",
                          seed=k)).position for k in (4, 4, 5)]
    assert np.array_equal(turned[0], turned[1])  # seeded
    assert not np.allclose(rows(turned[0]), rows(turned[2]))
    # a rigid turn about the placed centre: distances to it and between spheres kept
    assert np.allclose(np.linalg.norm(turned[0] - at, axis=1),
                       np.linalg.norm(s.position - at, axis=1), atol=1e-15)
    pair = lambda p: np.linalg.norm(p[:, None] - p[None], axis=2)  # noqa: E731
    assert np.allclose(pair(turned[0]), pair(s.position), atol=1e-15)
    assert not np.allclose(turned[0], s.position)
    q = random_rotation(4)
    assert np.allclose(q @ q.T, np.eye(3), atol=1e-14) and np.linalg.det(q) == pytest.approx(1.0)
    # velocity and constraint like the other groups
    s = build(group(path, outer_diameter=5e-6, velocity=[1e-3, 0, 0], constraint="fixed"))
    assert np.all(s.velocity[:, 0] == 1e-3) and np.all(s.constraint == 1)


def test_overlap_tolerance_accepted_and_refused_with_the_numbers(tmp_path):
    # simple cubic, neighbours overlapping by 0.3 nm: the adhesion of a settled packing
    pos = lattice(n=8, spacing=2 * R - 0.3e-9)
    path = write_h5(tmp_path / "touch.h5", pos, R)
    s = build(group(path, outer_diameter=5e-6))
    rep = aggregate_report(ParticlesConfig(groups=[group(path, outer_diameter=5e-6)]))[0]
    assert rep["max_overlap"] == pytest.approx(0.3e-9, rel=1e-3)
    off = s.position - s.position.mean(axis=0)
    d = np.linalg.norm(off[:, None] - off[None], axis=2)
    touching = int(np.count_nonzero(np.triu(d < 2 * R, 1)))
    assert rep["contacts"] == touching > 0
    assert rep["coordination_number"] == pytest.approx(2 * touching / len(s))
    with pytest.raises(ValueError) as exc:
        build(group(path, outer_diameter=5e-6, overlap_tolerance="0.2 nm"))
    text = str(exc.value)
    assert "groups[0].overlap_tolerance" in text and "more than 2e-10 m" in text
    assert "3e-10 m" in text and f"{rep['contacts']} pair(s)" in text
    # the project-wide tolerance still holds for a list group of the same two spheres
    items = [{"position": list(pos[k] + 1e-6), "radius": R, "density": 2500} for k in (0, 1)]
    with pytest.raises(ValueError, match="overlap by 3e-10 m"):
        build({"kind": "list", "items": items})
    # and between the aggregate and another group, however small the overlap
    agg = group(path, outer_diameter=5e-6)
    top = build(agg).position
    k = int(np.argmax(top[:, 2]))
    above = [top[k, 0], top[k, 1], top[k, 2] + 2 * R - 0.2e-9]
    near = {"kind": "list", "items": [{"position": above, "radius": R, "density": 2500}]}
    with pytest.raises(ValueError, match=r"groups\[1\].items\[0\] overlap by 2e-10 m.*"
                                         r"overlap_tolerance applies between its own"):
        build(agg, near)


def test_larger_than_packing_refused_naming_field_and_numbers(jittered, tmp_path):
    pos, path = jittered  # spans about 0 to 11 um on each axis
    with pytest.raises(ValueError) as exc:
        build(group(path, outer_diameter=11.5e-6))
    text = str(exc.value)
    assert "groups[0].outer_diameter: 1.15e-05 m is larger than the packing" in text
    assert "1000 spheres" in text and "spans" in text and "along x" in text
    lo = (pos[:, 0] - R).min()
    assert f"{lo:.4g} to" in text
    # a periodic packing: the period bounds the diameter (no sphere twice)
    per = write_h5(tmp_path / "per.h5", pos, R, lengths=[11e-6] * 3, periodic=[True, True, False])
    build(group(per, outer_diameter=10e-6, centre=[0.0, 0.0, 5.25e-6]))
    with pytest.raises(ValueError, match=r"outer_diameter: 1.15e-05 m is larger than the "
                                         r"packing's periodic box along x \(1.1e-05 m"):
        build(group(per, outer_diameter=11.5e-6))


@pytest.mark.parametrize("inner", [6e-6, 7e-6])
def test_hollow_core_not_smaller_than_outer_refused(jittered, inner):
    _, path = jittered
    with pytest.raises(ValidationError, match=rf"inner_diameter \({inner:g} m\) must be smaller "
                                              r"than outer_diameter \(6e-06 m\)"):
        ParticlesConfig(groups=[group(path, outer_diameter=6e-6, inner_diameter=inner)])
    scene = _dry_scene(path, inner_diameter=inner)
    with pytest.raises(ConfigError) as exc:
        load_scene(scene)
    assert "particles.groups.0" in exc.value.format() and "inner_diameter" in exc.value.format()


def test_empty_aggregate_refused(tmp_path):
    pos = lattice(n=8, spacing=1.5e-6)
    path = write_h5(tmp_path / "sparse.h5", pos, R)
    between = (pos[0] + 0.75e-6).tolist()  # the middle of a lattice cell
    with pytest.raises(ValueError, match=r"outer_diameter: the aggregate is empty: no sphere of "
                                         r"the packing .*512 spheres"):
        build(group(path, outer_diameter=1.5e-6, centre=between))
    # about a lattice point: it and its six neighbours, all inside the core
    centre = [3.5 * 1.5e-6] * 3
    with pytest.raises(ValueError, match=r"inner_diameter: the aggregate is empty.*core of "
                                         r"inner_diameter 3.1e-06 m \(7 spheres before"):
        build(group(path, outer_diameter=3.2e-6, inner_diameter=3.1e-6, centre=centre))


def test_does_not_fit_in_the_box(jittered):
    _, path = jittered
    with pytest.raises(ValueError, match=r"groups\[0\].position: the aggregate does not fit in "
                                         r"the box along z: about 2e-06 m its spheres span"):
        build(group(path, outer_diameter=6e-6, position=[6e-6, 6e-6, 2e-6]))
    with pytest.raises(ValueError, match=r"spans .* along x, more than the periodic box "
                                         r"\(5e-06 m\)"):
        build(group(path, outer_diameter=6e-6, position=[2.5e-6, 6e-6, 6e-6]),
              box=[5e-6, 12e-6, 12e-6], periodic=(True, True, False))


def _checkpoint(path, pos, rad, lengths, periodic, prefix="dem/particles"):
    from ibmflow.output.checkpoint import write_checkpoint

    scene = {"domain": {"lengths": list(lengths), "boundaries": {
        ax: {"kind": "periodic"} if p else {"kind": "wall"} for ax, p in zip("xyz", periodic)}}}
    n = len(rad)
    write_checkpoint(path, {f"{prefix}/position": pos, f"{prefix}/radius": rad,
                            f"{prefix}/velocity": np.zeros((n, 3)), "step": np.int64(10)},
                     {"scene": json.dumps(scene)})
    return path


def test_each_source_format(tmp_path, monkeypatch):
    import re

    from ibmflow.output.particle_series import _create

    monkeypatch.chdir(tmp_path)
    L = 8.8e-6
    pos = lattice(n=8, spacing=1.1e-6, jitter=0.02e-6, seed=3)
    rad = np.full(len(pos), R)
    box = [L, L, 10e-6]
    seam = np.array([0.3e-6, 8.7e-6, 4.4e-6])  # at the periodic seam of x and y
    middle = np.array([4.4e-6, 4.4e-6, 4.4e-6])

    def expected(c, periodic):
        d = pos - c
        for a in range(3):
            if periodic[a]:
                d[:, a] -= L * np.round(d[:, a] / L)
        return rows(d[np.linalg.norm(d, axis=1) <= 3e-6])

    def cut(packing, c):
        s = build(group(str(packing), outer_diameter=6e-6, centre=c.tolist()))
        return rows(s.position - 6e-6)

    # a checkpoint: the stored scene gives the periodic axes, so the cut wraps across them
    (tmp_path / "runs" / "pk" / "checkpoints").mkdir(parents=True)
    ck = _checkpoint(tmp_path / "runs" / "pk" / "checkpoints" / "ckpt_000000010.h5", pos, rad,
                     box, (True, True, False))
    want = expected(seam, (True, True, False))
    assert len(want) > len(expected(seam, (False, False, False)))
    for source in (ck, "runs/pk/checkpoints", "runs/pk"):
        assert np.allclose(cut(source, seam), want, atol=1e-15)
    # a scene file: its run folder's newest checkpoint
    (tmp_path / "pk.yaml").write_text("name: pk\n")
    assert np.allclose(cut("pk.yaml", seam), want, atol=1e-15)
    # a run without interactions keeps its particles under particles/
    _checkpoint(tmp_path / "plain_ckpt.h5", pos, rad, box, (True, True, False), prefix="particles")
    assert np.allclose(cut("plain_ckpt.h5", seam), want, atol=1e-15)
    # a particle series: its last record; scene.json beside it gives the box
    rec = {"time": np.array([0.0, 1.0]), "step": np.array([0, 10]),
           "position": np.stack([pos + 1e-6, pos])}
    (tmp_path / "series").mkdir()
    _create(tmp_path / "series" / "particles.h5", np.arange(len(pos)), rad, ["position"], rec,
            {"scene": "pk"})
    flat = expected(middle, (False, False, False))
    assert np.allclose(cut("series/particles.h5", middle), flat, atol=1e-15)
    (tmp_path / "series" / "scene.json").write_text(json.dumps(
        {"domain": {"lengths": box, "boundaries": {"x": {"kind": "periodic"},
                                                   "y": {"kind": "periodic"},
                                                   "z": {"kind": "wall"}}}}))
    assert np.allclose(cut("series", seam), want, atol=1e-15)
    # HDF5 of position and radius, at the root or under particles/, radii one per sphere
    assert np.allclose(cut(write_h5("a.h5", pos, rad), middle), flat, atol=1e-15)
    assert np.allclose(cut(write_h5("b.h5", pos, rad, under="particles/", lengths=box,
                                    periodic=[True, True, False]), seam), want, atol=1e-15)
    # what cannot be read says what was looked for
    (tmp_path / "junk.h5").write_bytes(b"not hdf5")
    for bad, words in [("junk.h5", "not an HDF5 file"), ("missing.h5", "does not exist"),
                       (write_h5("c.h5", pos[:, :2], rad), "not (N, 3)"),
                       ("runs", "holds no checkpoint"), ("other.yaml", "cannot read the scene")]:
        with pytest.raises(ValueError, match=rf"groups\[0\].packing: .*{re.escape(words)}"):
            build(group(bad, outer_diameter=6e-6))
    (tmp_path / "fresh.yaml").write_text("name: fresh\n")
    with pytest.raises(ValueError, match=r"no checkpoint .* run it first"):
        build(group("fresh.yaml", outer_diameter=6e-6))


def _dry_scene(packing, steps=5, **kw):
    return {"name": "aggregate_rest",
            "domain": {"lengths": BOX, "cells": [2, 2, 2],
                       "boundaries": {"x": "periodic", "y": "periodic", "z": "wall"}},
            "time": {"steps": steps, "dt": "0.2 us"},
            "particles": {"groups": [group(str(packing), outer_diameter=6e-6, **kw)]},
            "interactions": [
                {"kind": "spring_dashpot", "normal_stiffness": "1 N/m", "restitution": 0.9,
                 "friction": 0.3},
                {"kind": "van_der_waals", "hamaker": 1e-22, "cutoff": "0.4 nm",
                 "outer_range": "20 nm"}]}


def test_short_dry_dem_run_of_an_aggregate(tmp_path):
    from ibmflow.simulation import Simulation

    # touching within 0.05 nm, near the contact's rest overlap under adhesion (0.026 nm)
    path = write_h5(tmp_path / "touch.h5", lattice(n=8, spacing=2 * R - 0.05e-9), R)
    scene = load_scene(_dry_scene(path, inner_diameter=3e-6))
    n = aggregate_report(scene.particles)[0]
    summary = Simulation(scene, 1).run()
    assert summary["steps"] == 5 and summary["stop_reason"] == "steps"
    part = summary["diagnostics"]["particles"]
    assert part["count"] == n["count"]
    assert part["contacts"] == n["contacts"] > 0  # no bond broken: adhesion holds it together
    assert part["max_speed"] < 1e-3


def test_example_scene_validates_with_a_packing(tmp_path, jittered):
    _, path = jittered
    scene = load_scene(os.path.join(ROOT, "examples", "aggregate.yaml"),
                       [f"particles.groups.0.packing={path}"])
    rep = aggregate_report(scene.particles)[0]
    assert rep["count"] > 50 and 0.3 < rep["solid_fraction"] < 0.7
    assert math.isclose(rep["outer_diameter"], scene.particles.groups[0].outer_diameter)


def test_validate_refuses_with_the_numbers_and_reports(tmp_path, jittered, capsys):
    import yaml

    from ibmflow.cli import main

    _, path = jittered
    scene = tmp_path / "agg.yaml"
    scene.write_text(yaml.safe_dump(_dry_scene(path)))
    assert main(["validate", str(scene), "--set", "particles.groups.0.outer_diameter=11.5 um"]) == 2
    err = capsys.readouterr().err
    assert "particles.groups[0].outer_diameter: 1.15e-05 m is larger than the packing" in err
    assert main(["validate", str(scene), "--set", "particles.groups.0.inner_diameter=7 um"]) == 2
    err = capsys.readouterr().err
    assert "particles.groups.0" in err
    assert "inner_diameter (7e-06 m) must be smaller than outer_diameter (6e-06 m)" in err
    assert main(["validate", str(scene)]) == 0
    cfg = load_scene(str(scene)).particles
    rep = aggregate_report(cfg)[0]
    (line,) = describe_aggregates(cfg)
    assert f"  {line}" in capsys.readouterr().out  # validate prints it
    assert f"aggregate of {rep['count']} spheres" in line
    assert f"solid fraction {rep['solid_fraction']:.3f}" in line and "coordination number" in line
