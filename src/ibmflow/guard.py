"""The stability guard, run after every step: non-finite values, a CFL number above the limit,
divergence above the threshold, a failed marker solve, particles through walls or through each
other stop the run in that step, naming the quantity, where, and the step; the last good state
is kept (``output.guard``) and saved where the run asks (``failure_checkpoint``)."""

from __future__ import annotations

import numpy as np

from ibmflow.box import wall_depth
from ibmflow.config.output import Guard
from ibmflow.fluid import operators as ops
from ibmflow.fluid.timestepper import RK3_IMAG_BOUND
from ibmflow.output.guard import scan as guard_scan
from ibmflow.state import LastGood, state_views


class InstabilityError(RuntimeError):
    """The run went unstable; the message names the quantity, where and the step."""


class StabilityGuard:
    def __init__(self, sim, config: Guard | None = None):
        self.sim = sim
        self.config = config if config is not None else Guard()
        self.last_good = LastGood()
        self.failure_checkpoint = None  # path where a failure saves the last good state
        self._start_rate: float | None = None  # sum max|u_i|/h_i of the field a step starts from

    def reset(self) -> None:
        """After a restart: nothing kept, the start field scanned anew."""
        self.last_good = LastGood()
        self._start_rate = None

    def before_step(self, sim) -> None:
        if self.last_good.state is None and self.config.keep_last_good:
            views = state_views(sim)
            bad = [k for k, v in views.items() if isinstance(v, np.ndarray)
                   and v.dtype.kind == "f" and not np.all(np.isfinite(v))]
            if bad:  # never kept as the state to fall back to
                raise InstabilityError(f"the state at step {sim.step_count} holds non-finite "
                                       f"values in {', '.join(bad)}")
            self.last_good.keep(views)  # the state a failure in this step falls back to
        if self._start_rate is None and sim.fluid is not None:
            speeds = guard_scan(sim.fluid.velocity, sim.grid.spacing)[0]
            self._start_rate = sum(s / hi for s, hi in zip(speeds, sim.grid.spacing))

    def __call__(self, sim) -> None:
        if sim.particles is not None:
            self._particles(sim)
        if sim.fluid is not None:
            self._fluid(sim)
        if self.config.keep_last_good:
            self.last_good.keep(state_views(sim))

    def _particles(self, sim) -> None:
        for name in ("position", "velocity", "angular_velocity"):
            bad = np.argwhere(~np.isfinite(getattr(sim.particles, name)))
            if bad.size:
                self.fail(f"particle {name}", f"non-finite particle {name}",
                          where=f"particle {bad[0][0]} ({len(bad)} values)")
        for check in (check_walls, check_pairs):
            found = check(sim)
            if found is not None:
                self.fail("particle position", *found)

    def _fluid(self, sim) -> None:
        failed = getattr(sim.forcing.scheme, "solve_failure", None) if sim.forcing else None
        if failed is not None and failed():
            ratio = sim.dt / sim.viscous_limit
            self.fail("marker solve", f"{failed()} at dt = {sim.dt:.4g} s, {ratio:.3g} x the "
                                      f"explicit viscous limit; lower time.dt (time.cfl with "
                                      f"dt: auto)")
        speeds, div, finite = guard_scan(sim.fluid.velocity, sim.grid.spacing)
        if not finite:
            self.fail("velocity", "non-finite velocity", where=self.where_nonfinite())
        rate = sum(s / hi for s, hi in zip(speeds, sim.grid.spacing))
        # the CFL number of the step's start field too: an implicit step at a far too large dt
        # damps the field it leaves, so the end field alone would pass it
        start = self._start_rate if self._start_rate is not None else rate
        self._start_rate = rate  # the end of this step is the start of the next
        cfl = sim.dt * max(rate, start)
        euler = len(sim.fluid.stages) == 1
        limit = self.config.cfl if self.config.cfl is not None else RK3_IMAG_BOUND
        if euler and self.config.cfl is None:
            # one IMEX Euler stage: forward-Euler advection is held stable by the implicit
            # diffusion while dt |u|^2 <= 2 nu (timestep.py), not by the RK3 bound
            number = sim.dt * sum(s * s for s in speeds) / (2.0 * sim.fluid.nu)
            if number > 1.0:
                self.fail("CFL", f"dt |u|^2 / (2 nu) = {number:.3g} exceeds 1, the stability "
                                 f"bound of forward-Euler advection with the implicit diffusion "
                                 f"(advective CFL number {cfl:.3g})", where=self._where_fastest())
        elif cfl > limit:
            self.fail("CFL", f"advective CFL number {cfl:.3g} exceeds the limit {limit:.3f}",
                      where=self._where_fastest())
        sim.last_cfl = cfl
        threshold = self.config.divergence
        if threshold == "auto":
            # forcing after the projection (seed eq. 68) leaves the interface
            # cells non-solenoidal by design: the automatic threshold does not apply there
            post = sim.forcing is not None and sim.forcing.scheme.stage == "post_projection"
            threshold = None if post else 1e-6 * rate
        if threshold is not None and not div <= threshold:
            self.fail("divergence", f"max |div u| {div:.3g} 1/s exceeds the threshold "
                                    f"{threshold:.3g} 1/s", where=self._where_divergence())

    # --- where ---------------------------------------------------------------------------------
    def _at(self, idx, comp: int | None = None) -> str:
        """Interior index ``idx`` of velocity component ``comp`` (None: a cell centre) and where
        it sits, in m."""
        g = self.sim.grid
        coords = g.component_coords(comp) if comp is not None else [g.centres(a) for a in range(3)]
        i, j, k = (int(n) for n in idx)
        x = [float(coords[a][n + 1]) for a, n in enumerate((i, j, k))]
        return f"cell ({i}, {j}, {k}), x = ({x[0]:.4g}, {x[1]:.4g}, {x[2]:.4g}) m"

    def _where_fastest(self) -> str:
        g, vel = self.sim.grid, self.sim.fluid.velocity
        best = max(range(3), key=lambda c: float(np.max(np.abs(g.interior(vel[c])))))
        comp = g.interior(vel[best])
        p = np.unravel_index(int(np.argmax(np.abs(comp))), comp.shape)
        return f"{'uvw'[best]} = {float(comp[p]):.3g} m/s at {self._at(p, best)}"

    def _where_divergence(self) -> str:
        g = self.sim.grid
        out = np.empty(g.cells)
        ops.divergence(*self.sim.fluid.velocity, *(1.0 / hi for hi in g.spacing), 1.0, out, -1)
        a = np.where(np.isfinite(out), np.abs(out), np.inf)
        return self._at(np.unravel_index(int(np.argmax(a)), a.shape))

    def where_nonfinite(self) -> str:
        sim = self.sim
        g = sim.grid
        for c, comp in enumerate(sim.fluid.velocity):
            bad = np.argwhere(~np.isfinite(g.interior(comp)))
            if bad.size:
                where = (f"{self._at(bad[0], c)} ({'uvw'[c]}, {len(bad)} of "
                         f"{g.interior(comp).size} cells)")
                good = self.last_good.state  # the pressure solve spreads a NaN: say where |u| peaked before
                if good is not None and int(good["step"]) < sim.step_count:
                    peak = [float(np.max(np.abs(g.interior(good[f"fluid/{n}"])))) for n in "uvw"]
                    c0 = int(np.argmax(peak))
                    a = np.abs(g.interior(good[f"fluid/{'uvw'[c0]}"]))
                    p = np.unravel_index(int(np.argmax(a)), a.shape)
                    where += (f"; the step before, the largest speed was {'uvw'[c0]} = {a[p]:.3g} m/s "
                              f"at {self._at(p, c0)}")
                return where
        return "unknown"

    def fail(self, quantity: str, message: str, where: str = "") -> None:
        sim = self.sim
        where = f" at {where}" if where else ""
        text = f"unstable at step {sim.step_count} (t = {sim.time:.6g} s): {message}{where}"
        good = self.last_good.full(sim)
        if good is not None and self.failure_checkpoint is not None:
            from ibmflow.output.checkpoint import write_checkpoint

            write_checkpoint(self.failure_checkpoint, good, {"reason": text})
            text += f"; last good state (step {int(good['step'])}) saved to {self.failure_checkpoint}"
        exc = InstabilityError(text)
        exc.quantity, exc.step, exc.last_good = quantity, sim.step_count, good
        raise exc


def _hint(sim, keeps: str) -> str:
    if not sim.scene.interactions:
        return (f"; the scene has no contact model, so nothing keeps spheres {keeps}: add one "
                f"under interactions")
    return "; the contact model is too soft for this impact"


def _xyz(x) -> str:
    return f"x = ({', '.join(f'{c:.4g}' for c in x)}) m"


def check_walls(sim) -> tuple[str, str] | None:
    """A sphere more than half its radius into a wall has gone through it: nothing in the scene
    keeps it out (no contact model) or the contact model is far too soft."""
    st, g = sim.particles, sim.grid
    for a in range(3):
        if g.periodic[a] or not len(st):
            continue
        x, r = st.position[:, a], st.radius
        depth = wall_depth(x, r, g.lengths[a])  # overlap with the nearer wall
        i = int(np.argmax(depth / r))
        if depth[i] > 0.5 * r[i]:
            side = "low" if x[i] < 0.5 * g.lengths[a] else "high"
            gap = abs(x[i] - (0 if side == "low" else g.lengths[a]))
            return (f"particle {i} has gone through the {side} {'xyz'[a]} wall (overlap "
                    f"{depth[i]:.4g} m; its centre is {gap:.4g} m from it, "
                    f"{'outside' if depth[i] > r[i] else 'inside'} the box, radius {r[i]:.4g} m)"
                    f"{_hint(sim, 'out of walls')}", _xyz(st.position[i]))
    return None


def check_pairs(sim) -> tuple[str, str] | None:
    """Two spheres overlapping by more than half the smaller radius have gone through each other:
    nothing repels them (no contact model) or the contact model is far too soft."""
    st, g = sim.particles, sim.grid
    if len(st) < 2:
        return None
    from ibmflow.particles.neighbours import candidate_pairs
    from ibmflow.box import minimum_image

    pairs = candidate_pairs(st.position, st.radius, np.asarray(g.lengths, dtype=np.float64),
                            np.asarray(g.periodic, dtype=np.bool_), 0.0)
    if not len(pairs):
        return None
    i, j = pairs[:, 0], pairs[:, 1]
    d = minimum_image(st.position[i] - st.position[j], g.lengths, g.periodic)
    rmin = np.minimum(st.radius[i], st.radius[j])
    overlap = st.radius[i] + st.radius[j] - np.sqrt(np.einsum("ij,ij->i", d, d))
    q = int(np.argmax(overlap / rmin))
    if overlap[q] <= 0.5 * rmin[q]:
        return None
    a, b = int(i[q]), int(j[q])
    return (f"particles {a} and {b} have gone through each other (overlap {overlap[q]:.4g} m, "
            f"radii {st.radius[a]:.4g} and {st.radius[b]:.4g} m){_hint(sim, 'apart')}",
            f"{_xyz(st.position[a])} and ({', '.join(f'{c:.4g}' for c in st.position[b])}) m")
