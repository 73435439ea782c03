"""Checks that span sections of a valid scene (each gives a field path and a message), and the
warnings for what is valid but probably unintended."""

from __future__ import annotations

import math

from ibmflow.config.scene import BaseScene

__all__ = ["cross_check", "scene_warnings"]


def scene_warnings(scene: BaseScene) -> list[str]:
    """Valid but probably unintended: attraction with no contact repulsion."""
    from ibmflow.interactions.checks import contact_warnings, plugin_errors
    from ibmflow.registry import REGISTRIES

    params = list(getattr(scene, "interactions", []))
    reg = REGISTRIES["interactions"]
    forces = None
    if any(getattr(reg.get(p.kind), "contact_repulsion", None) is None for p in params):
        outer = _outer_step(scene)
        forces = plugin_errors(scene, outer[0] if outer else 1e-6)[1]
    return contact_warnings(params, forces)


def _has_prescribed(particles) -> bool:
    for g in particles.groups:
        items = getattr(g, "items", None) or [g]
        if any(getattr(it, "constraint", "free") == "prescribed" for it in items):
            return True
    return False


def _stage_errors(scene: BaseScene, particles) -> list[tuple[str, str]]:
    """A stage's walls must be the domain's walls, sliding along themselves; a criterion on
    particles needs particles."""
    errors = []
    if scene.time.end is None and scene.time.steps is None and not scene.stages:
        errors.append(("time", "give end (simulated time) or steps (or stages, each with its end)"))
    dom = scene.domain
    for i, st in enumerate(scene.stages):
        for ax, w in st.walls.items():
            a = "xyz".index(ax)
            if dom.periodic[a]:
                errors.append((f"stages.{i}.walls.{ax}", f"axis {ax} is periodic in this domain; "
                               f"a stage can set the velocity of walls only ("
                               f"{', '.join(x for x, p in zip('xyz', dom.periodic) if not p) or 'none here'})"))
                continue
            for side in ("low", "high"):
                ws = getattr(w, side)
                if ws is not None and ws.velocity[a] != 0.0:
                    errors.append((f"stages.{i}.walls.{ax}.{side}.velocity", "the wall-normal "
                                   "component must be 0 (walls do not move through the fluid)"))
        if st.until is not None and particles is None:
            errors.append((f"stages.{i}.until.quantity", f"{st.until.quantity} needs particles"))
    names = [st.name for st in scene.stages]
    for i, n in enumerate(names):
        if n in names[:i]:
            errors.append((f"stages.{i}.name", f"stage name {n!r} is used twice"))
    return errors


def cross_check(scene: BaseScene) -> list[tuple[str, str]]:
    """Checks that span sections (each returns field path and message)."""
    from ibmflow.config.resources import memory_errors
    from ibmflow.fluid.timestepper import viscous_dt_limit
    from ibmflow.grid import Grid
    from ibmflow.registry import REGISTRIES

    errors = memory_errors(scene)  # before anything is placed or allocated
    if errors:
        return errors
    dom = scene.domain
    if scene.driving.kind != "none":
        a = "xyz".index(scene.driving.axis)
        if not dom.periodic[a]:
            errors.append(("driving.axis", f"driving must be along a periodic axis; "
                                           f"{scene.driving.axis} has walls"))
        if scene.fluid is None:
            errors.append(("driving", "driving needs a fluid section"))
    particles = getattr(scene, "particles", None)
    errors += _stage_errors(scene, particles)
    forcing = getattr(scene, "forcing", None)
    interactions = getattr(scene, "interactions", [])
    state, built = None, True  # the spheres, built once for the checks that need them
    if particles is not None:  # overlaps and walls: refused in dry scenes as in wet ones
        from ibmflow.config.placement import scene_particles

        try:
            state = scene_particles(scene)
        except ValueError as exc:
            built = False
            errors.append(("particles", str(exc)))
    if interactions and particles is None:
        errors.append(("interactions", "interactions need a particles section"))
    if interactions and particles is not None and _has_prescribed(particles):
        errors.append(("particles", "constraint prescribed is not supported with interactions "
                                    "(the DEM moves only free, fixed and lateral_fixed spheres)"))
    if scene.fluid is None:
        if particles is None:
            errors.append(("fluid", "a scene needs a fluid section, or particles for a dry DEM run"))
        if forcing is not None:
            errors.append(("forcing", "an immersed-boundary scheme needs a fluid section"))
        if scene.time.dt == "auto" and scene.time.dt_max is None:
            errors.append(("time.dt", "a dry DEM run needs a fixed dt (or dt_max); the DEM "
                                      "sub-steps it by the contact time"))
    else:
        if particles is not None and forcing is None:
            errors.append(("forcing", "particles in a fluid need an immersed-boundary scheme: "
                                      "forcing.kind one of " + ", ".join(REGISTRIES["forcing"].names())))
        if forcing is not None and particles is not None and not errors:
            errors += REGISTRIES["forcing"].get(forcing.kind).check(forcing, scene)
        grid = Grid(dom.n, dom.lengths, dom.periodic)
        limit = viscous_dt_limit(grid, scene.fluid.nu)
        t = scene.time
        if (t.viscous != "explicit" and particles is not None and t.dt != "auto"
                and t.dt > limit and forcing is not None):
            from ibmflow.forcing.base import large_dt_refusal

            why = large_dt_refusal(scene)
            if why:
                errors.append(("time.dt", f"dt = {t.dt:.4g} s exceeds {limit:.4g} s, the explicit "
                                          f"viscous limit of this grid, up to which {t.viscous} "
                                          f"with particles is accurate here: {why}; lower dt or "
                                          f"use dt: auto"))
        if t.advection == "galilean":
            errors += _galilean_errors(dom)
        if t.scheme == "euler" and t.viscous == "explicit":
            errors.append(("time.scheme", "euler takes advection forward Euler, stable only with "
                                          "the viscous term implicit: set time.viscous: "
                                          "crank_nicolson or backward_euler, or scheme: rk3"))
        elif t.scheme == "euler" and particles is not None and forcing is not None:
            from ibmflow.forcing.base import large_dt_refusal

            why = large_dt_refusal(scene)
            if why:
                errors.append(("time.scheme", f"euler is for steps far past the explicit viscous "
                                              f"limit, which this forcing cannot take: {why}; "
                                              f"use scheme: rk3"))
        if t.viscous == "explicit" and t.dt != "auto" and t.dt > limit:
            errors.append(("time.dt", f"dt = {t.dt:.4g} s exceeds the explicit viscous stability "
                                      f"limit {limit:.4g} s of RK3 on this grid "
                                      f"(nu dt |lambda_max| <= 2.513, lambda_max of the discrete Laplacian); lower dt or set "
                                      f"time.viscous: crank_nicolson or backward_euler"))
    for section in ("initial", "reference"):
        params = getattr(scene, section, None)
        if params is not None:
            errors += REGISTRIES[section].get(params.kind).check(params, scene)
    start, end = scene.averaging.start, scene.time.end
    if start is not None and end is not None and start >= end:
        errors.append(("averaging.start", f"the window starts at {start:g} s, at or after the end "
                                          f"of the run (time.end = {end:g} s): no step to average"))
    if interactions and particles is not None and built:
        from ibmflow.interactions.checks import plugin_errors
        from ibmflow.registry import PluginError

        outer = _outer_step(scene)
        plugin = plugin_errors(scene, outer[0] if outer else 1e-6)[0]
        errors += plugin
        if not plugin:
            try:
                errors += _substep_check(scene, state)
            except PluginError as exc:
                i = next(i for i, p in enumerate(interactions) if p.kind == exc.kind)
                errors.append((f"interactions.{i}", str(exc)))
    from ibmflow.output.particle_series import check_scene

    errors += check_scene(scene)
    return errors


def _galilean_errors(dom) -> list[tuple[str, str]]:
    per = [(ax, n) for ax, n, p in zip("xyz", dom.cells, dom.periodic) if p]
    if not per:
        return [("time.advection", "galilean corrects advection along periodic axes; this "
                                   "domain has none (use central)")]
    return [("time.advection", f"galilean needs at least 5 cells along each periodic axis "
                               f"(its stencil spans 5); {ax} has {n}") for ax, n in per if n < 5]


def _outer_step(scene: BaseScene) -> tuple[float, str] | None:
    """The largest step ``Simulation.choose_dt`` can take, and where it comes from."""
    from ibmflow.fluid.timestepper import RK3_IMAG_BOUND, viscous_dt_limit
    from ibmflow.forcing.base import large_dt_refusal
    from ibmflow.grid import Grid
    from ibmflow.model import build_grid
    from ibmflow.timestep import driving_velocity_scale

    t = scene.time
    if t.dt != "auto":
        dt, step = float(t.dt), "time.dt"
    elif scene.fluid is None:
        if t.dt_max is None:
            return None  # reported above
        dt, step = float(t.dt_max), "time.dt_max"
    elif t.viscous != "explicit" and not large_dt_refusal(scene):
        # past the explicit viscous limit: the advective CFL at the scene's velocity scale
        # (``TimeStepControl._auto``; the flow's and the particles' own speeds only lower it)
        grid = build_grid(scene)
        u = driving_velocity_scale(scene, grid)
        dt = t.cfl * RK3_IMAG_BOUND / sum(u / h for h in grid.spacing) if u > 0 else math.inf
        step = (f"dt: auto, at most time.cfl = {t.cfl:g} x the advective limit at the scene's "
                f"velocity scale {u:.4g} m/s")
    else:  # with particles dt: auto is held to cfl x the explicit viscous limit
        dom = scene.domain
        dt = t.cfl * viscous_dt_limit(Grid(dom.n, dom.lengths, dom.periodic), scene.fluid.nu)
        step = f"dt: auto, at most time.cfl = {t.cfl:g} x the explicit viscous limit"
    if t.dt == "auto" and t.dt_max is not None and t.dt_max < dt:
        dt, step = float(t.dt_max), "time.dt_max"
    if t.end is not None and t.end < dt:
        dt, step = float(t.end), "time.end"
    if not math.isfinite(dt):
        return None  # no bound before the flow develops; the run checks each step
    return dt, step


def _substep_check(scene: BaseScene, state) -> list[tuple[str, str]]:
    """DEM sub-steps per outer step within dem.max_substeps (``ibmflow.dem.limits``)."""
    from ibmflow.dem.limits import pair_scales, substep_errors

    dom = scene.domain
    outer = _outer_step(scene)
    if outer is None:
        return []
    if state is None:
        from ibmflow.config.placement import scene_particles

        try:
            state = scene_particles(scene)
        except ValueError as exc:
            return [("particles", str(exc))]
    dt, step = outer
    scales = pair_scales(state.mass, state.radius, state.constraint, not all(dom.periodic))
    return substep_errors(list(scene.interactions), scales, scene.dem.steps_per_contact, dt,
                          scene.dem.max_substeps, step,
                          "fluid step" if scene.fluid is not None else "step (no fluid)")
