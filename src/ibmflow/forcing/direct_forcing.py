"""Direct forcing with a regularised delta kernel (Uhlmann 2005; multi-direct forcing, Breugem 2012).

Lagrangian markers cover each sphere at about one grid spacing apart (Uhlmann's N_L ~ pi/3 (12
r^2/h^2 + 1)), retracted inwards by ``retraction`` h (Breugem 2012: 0.3 h for passes; 0.35 h for
the solved system). Per RK stage: interpolate the predicted velocity to the markers with the kernel
(seed eqs. 41–42), F = (U_d - U) / dt (44–45), spread F back to the grid (46) with the marker
volume dV_l = pi h (12 r^2 + h^2) / (3 N_L). Neighbouring markers share grid nodes, so one such
pass leaves a slip at the markers. ``solver: cg`` (default) solves the markers' coupled system for
the forces that remove it to a relative residual ``tolerance`` (conjugate gradients, as in the
implicit marker systems of Taira & Colonius 2007 and Kempe & Froehlich 2012); ``solver: passes``
repeats the pass ``iterations`` times (multi-direct forcing, Luo et al. 2007, Breugem 2012), whose
slip left over is proportional to dt (docs/forcing.md). The kernel's discrete partition of unity
makes the grid force equal to the marker force to round-off (momentum exchange).
"""

from __future__ import annotations

from typing import Annotated, Literal

import numba
import numpy as np
from pydantic import Field

from ibmflow.forcing.base import CouplingParams, ForcingScheme
from ibmflow.forcing.kernels import KERNELS, SUPPORT
from ibmflow.forcing.marker_implicit import apply_implicit
from ibmflow.forcing.marker_solve import force_markers_cg
from ibmflow.forcing.markers import (contact_zone, force_markers, marker_stencils,
                                     sphere_markers)

# implicit solve: a marker system left above this relative residual has failed (it stops the run)
MARKER_FAILURE = 0.1
# the markers' default inward retraction (grid spacings) per solver: Breugem's 0.3 h is for
# multi-direct forcing, whose slip left over shrinks the body; the solved system leaves none and
# needs more (docs/forcing.md, "Marker retraction")
RETRACTION = {"cg": 0.35, "passes": 0.3}


class DirectForcing(ForcingScheme):
    stage = "pre_projection"
    reads_covered = False  # markers only: the covered nodes are the inside-fluid integral's

    class Params(CouplingParams):
        kind: Literal["direct_forcing"] = "direct_forcing"
        virtual_mass: Annotated[float, Field(ge=0.0, le=4.0)] = Field(
            2.0, description="virtual-mass coefficient C_V of the stabilised particle update "
                             "(Schwarz et al. 2015); 2 for the solved marker system, which moves "
                             "the kernel's shell of fluid with the particle within a step (C_V = 1 "
                             "grows 3.5 % per step at density ratio 1.05, 5 cells per diameter)")
        kernel: Literal["peskin4", "roma3"] = Field("roma3", description="regularised delta kernel")
        retraction: Annotated[float, Field(ge=0.0, le=1.0)] | None = Field(
            None, description="inward marker retraction in grid spacings; unset: 0.35 with "
                              "solver cg (its solved marker system, calibrated on Zick & "
                              "Homsy's drag and Hofmann's torque; docs/forcing.md, 'Marker "
                              "retraction'), 0.3 with passes (Breugem 2012)")
        wall_nodes: Literal["reflect", "wall_velocity"] = Field(
            "reflect", description="kernel nodes beyond a wall: reflect reads the field "
                                   "reflected odd about the wall (2 u_w - u at the mirror: "
                                   "exact for a linear profile); wall_velocity reads the "
                                   "wall's velocity there (docs/forcing.md, 'Kernels at a "
                                   "wall')")
        solver: Literal["cg", "passes"] = Field(
            "cg", description="cg: the marker system solved to `tolerance`; passes: `iterations` "
                              "multi-direct forcing passes (Breugem 2012)")
        tolerance: Annotated[float, Field(gt=0.0, lt=1.0)] = Field(
            1e-6, description="cg: relative residual of the marker velocities")
        viscous_tolerance: Annotated[float, Field(gt=0.0, lt=1.0)] = Field(
            1e-3, description="cg with an implicit time.viscous: relative residual of the "
                              "marker velocities in the system coupled through the implicit "
                              "viscous solve (each iteration one Helmholtz solve)")
        viscous_preconditioner: Literal["per_particle", "reference"] = Field(
            "per_particle", description="cg with an implicit time.viscous: per_particle "
                                        "solves each particle's marker system in its box; "
                                        "reference applies one sphere's dense least-squares "
                                        "commutator to every particle, where all have one "
                                        "radius (cheaper per iteration, for loose "
                                        "viscous_tolerance such as 1e-2; docs/forcing.md)")
        max_iterations: Annotated[int, Field(ge=1, le=500)] = Field(
            10, description="cg: iterations per particle, component and stage at most (the "
                            "solve goes on from the last step's solution, so a steady state "
                            "meets the constraint whatever the cap; docs/forcing.md)")
        viscous_max_iterations: Annotated[int, Field(ge=1, le=500)] = Field(
            50, description="cg with an implicit time.viscous: iterations of the system "
                            "coupled through the implicit viscous solve per stage at most")
        viscous_stall: Annotated[int, Field(ge=1, le=500)] = Field(
            6, description="cg with an implicit time.viscous: the solve stops after this many "
                           "iterations without a smaller residual (a crowded suspension's "
                           "levels off near 1e-3 and then wanders; a large rigid body's "
                           "plateaus for tens of iterations before it falls again: "
                           "docs/forcing.md, 'The aggregates at 10 cells per diameter')")
        iterations: Annotated[int, Field(ge=1, le=20)] = Field(
            2, description="passes: multi-direct forcing passes per stage (Luo 2007, Breugem 2012)")
        contact_bodies: Annotated[float, Field(ge=0.0, le=0.1)] | None = Field(
            None, description="cg with an implicit time.viscous and a DEM: free particles "
                              "whose surfaces are closer than this fraction of the smaller "
                              "radius move as one rigid body in the marker solve, their "
                              "contacts carrying its internal stress (docs/forcing.md, "
                              "'Touching particles as one body'); unset: each particle alone, "
                              "its last contact force a known load")
        body_core: Annotated[int, Field(ge=1, le=12)] = Field(
            1, description="with contact_bodies: the bodies are the connected sets of the "
                           "k-core of the touching pairs (the particles left with at least "
                           "this many touching neighbours among themselves) with the "
                           "particles that touch them; 3 for frictional contacts without "
                           "rolling resistance, which hold a sphere from three points "
                           "(docs/forcing.md, 'Which touching particles are rigid'); 1: "
                           "every connected set")
        contact_zone: Annotated[float, Field(ge=0.0, le=4.0)] = Field(
            0.0, description="cg with an implicit time.viscous: markers closer than this many "
                             "grid spacings to another particle's surface (not of their own "
                             "body) are left out of the marker system, so that nearly touching "
                             "particles are not held together by the grid nodes their kernels "
                             "share (docs/forcing.md, 'Near contact'); 0: every marker")
        marker_spacing: Annotated[float, Field(gt=0.3, le=2.0)] = Field(
            1.0, description="marker spacing on the surface in grid spacings")

        def marker_retraction(self) -> float:
            """The markers' inward retraction in grid spacings: the set one, or the solver's."""
            return self.retraction if self.retraction is not None else RETRACTION[self.solver]

    @classmethod
    def check(cls, params, scene) -> list[tuple[str, str]]:
        errors = super().check(params, scene)
        if params.contact_bodies is not None:  # bodies exist only in the implicit marker solve
            missing = [why for bad, why in (
                (params.solver != "cg", f"solver: cg (this scene: {params.solver})"),
                (scene.time.viscous == "explicit", "an implicit time.viscous (crank_nicolson or "
                                                   "backward_euler; this scene: explicit)"),
                (not getattr(scene, "interactions", []), "interactions (a DEM)")) if bad]
            if missing:
                errors.append(("forcing.contact_bodies", "touching particles are one body only "
                               "in the marker solve inside the implicit viscous step with a DEM; "
                               "it needs " + ", ".join(missing) + "; unset it or add them"))
        if params.contact_zone > 0.0 and (params.solver != "cg"
                                          or scene.time.viscous == "explicit"):
            errors.append(("forcing.contact_zone", "markers are left out only of the marker "
                           "system inside the implicit viscous step (solver: cg and time.viscous "
                           "crank_nicolson or backward_euler); set it to 0 or use them"))
        if params.body_core != 1 and params.contact_bodies is None:
            errors.append(("forcing.body_core", f"{params.body_core} neighbours make a body "
                           "only with forcing.contact_bodies (the gap below which particles "
                           "touch); set it, or leave body_core at 1"))
        return errors

    @classmethod
    def large_dt_refusal(cls, params) -> str:
        if params.solver != "cg":
            return ("direct_forcing with solver: passes forces the fluid outside the implicit "
                    "viscous solve; use solver: cg, whose marker system includes it")
        return ""

    def __init__(self, params, grid, rho_f):
        super().__init__(params, grid, rho_f)
        self.margin = SUPPORT[params.kernel] // 2 + 2
        self._radii = None
        self.last_iterations = 0  # cg: the most iterations any particle needed, last stage
        self._stage, self._adt = 0, 0.0
        self._pending = None
        # (marker, particle): markers near another particle's surface (``contact_zone``)
        self.zone = (np.zeros(0, np.int64), np.zeros(0, np.int64))
        self.wall_impulse = np.zeros((3, 2, 3))  # the images' impulse on the walls (_to_walls)
        # Crank–Nicolson: (V, W, M^-1 per axis, I^-1), the particles' velocities before this
        # stage's impulse and their mobilities (rho_f over mass), set by the coupling per stage
        self.stage_motion = None
        self.step_residual = 0.0  # implicit solve: the largest relative residual of the step
        # implicit solve over the run: stages, iterations summed, most iterations, worst residual
        self.solve_stats = [0, 0, 0, 0.0]

    def solve_failure(self) -> str:
        """Why the last step's marker solve failed ('' if it did not)."""
        if not self._implicit() or self.step_residual <= MARKER_FAILURE:
            return ""
        return (f"the marker system inside the implicit viscous solve ended at relative residual "
                f"{self.step_residual:.3g} (tolerance {self.params.viscous_tolerance:g}, failure "
                f"above {MARKER_FAILURE:g}; viscous_max_iterations "
                f"{self.params.viscous_max_iterations})")

    def update_geometry(self, state, origin, solid, B) -> None:
        if self._radii is None or not np.array_equal(self._radii, state.radius):
            self._build_markers(state)
        g = self.grid
        self.B = B
        self.dims = np.array([g.cells[a] if g.periodic[a] and B >= g.cells[a] else B
                              for a in range(3)], dtype=np.int64)
        shape = (len(state.radius), 3, 3, int(self.dims.max()))
        if getattr(self, "GMAP", None) is None or self.GMAP.shape != shape:
            self.GMAP = np.full(shape, -1, np.int64)
        marker_stencils(state.position, self.mk_start, self.mk_dir, self.mk_r, np.array(g.spacing),
                        np.array(g.periodic), np.array(g.cells), KERNELS[self.params.kernel], B,
                        self.IDX, self.W, self.LOC, self.GMAP, self.IMG,
                        self.params.wall_nodes == "reflect")
        self.zone = contact_zone(state.position, state.radius, self.mk_start, self.mk_dir,
                                 self.mk_r, g.lengths, g.periodic,
                                 self.params.contact_zone * min(g.spacing))
        self._walls_at = None
        self.refresh_walls()

    def refresh_walls(self) -> None:
        """The interpolation's constant part at walls: sum W u + AFF is the velocity at a
        marker (taken again where the walls' speeds changed)."""
        if getattr(self, "IMG", None) is None:  # no markers yet
            return
        wv = np.asarray(self.grid.wall_velocity, float)
        if self._walls_at is not None and np.array_equal(self._walls_at, wv):
            return
        self._walls_at = wv.copy()
        self.AFF[...] = self._image_factor() * np.einsum("lcas,asc->lc", self.IMG, wv)

    def _build_markers(self, state) -> None:
        h = min(self.grid.spacing)
        hm = self.params.marker_spacing * h
        starts, dirs, rs, dvs = [0], [], [], []
        for r in state.radius:
            rm = r - self.params.marker_retraction() * h
            n = max(6, int(round(np.pi / 3 * (12 * rm**2 / hm**2 + 1))))
            dirs.append(sphere_markers(n))
            n = len(dirs[-1])
            rs.append(np.full(n, rm))
            dvs.append(np.full(n, np.pi * h * (12 * rm**2 + h**2) / (3 * n)))
            starts.append(starts[-1] + n)
        self.mk_start = np.array(starts, dtype=np.int64)
        self.mk_dir = np.concatenate(dirs) if dirs else np.zeros((0, 3))
        self.mk_r = np.concatenate(rs) if rs else np.zeros(0)
        self.mk_dv = np.concatenate(dvs) if dvs else np.zeros(0)
        self._radii = state.radius.copy()
        nk = SUPPORT[self.params.kernel]
        self.IDX = np.full((self.mk_r.size, 3, 3, nk), -1, np.int64)
        self.LOC = np.full((self.mk_r.size, 3, 3, nk), -1, np.int64)
        self.W = np.zeros((self.mk_r.size, 3, 3, nk))
        self.IMG = np.zeros((self.mk_r.size, 3, 3, 2))  # weights beyond walls (marker_stencils)
        self.AFF = np.zeros((self.mk_r.size, 3))  # and the constant part they give
        self._iters = np.zeros(len(state.radius), np.int64)
        self._X = np.zeros((3, self.mk_r.size, 3))  # cg: last marker solution per RK stage
        self._X_adt = np.zeros(3)
        if self._pending is not None:
            self._take_pending()

    def begin_stage(self, stage: int, adt: float) -> None:
        self._stage, self._adt = stage, adt
        if stage == 0:
            self.wall_impulse[...] = 0.0

    def _image_factor(self) -> float:
        """What a node beyond a wall reads, per unit of its weight: 2 u_w - u at the mirror
        (reflect), or u_w (wall_velocity)."""
        return 2.0 if self.params.wall_nodes == "reflect" else 1.0

    def _to_walls(self, x: np.ndarray) -> None:
        """The walls' share of the marker impulses x (per unit density, (markers, 3)): what a
        marker's kernel would spread beyond a wall is not given to the fluid (w x, w the weight
        beyond), and a reflected kernel spreads -w x at the image, so fluid and particle
        together lose w x (wall_velocity) or 2 w x (reflect) to the wall. Added to
        ``wall_impulse[axis, side, component]``, the walls' impulse on the suspension (N s)
        over the step, which the wall stresses of the rheology include."""
        if self.IMG.size and np.any(self.IMG):
            self.wall_impulse -= self._image_factor() * self.rho_f * np.einsum(
                "lcas,lc->asc", self.IMG, x * self.mk_dv[:, None])

    def state_dict(self) -> dict:
        if self.params.solver != "cg" or self._radii is None:
            return {}
        return {"marker_x": self._X, "marker_x_adt": self._X_adt}

    def load_state_dict(self, d: dict) -> None:
        if "marker_x" in d:  # taken up when the markers are built, or now if they are
            self._pending = (np.array(d["marker_x"]), np.array(d["marker_x_adt"]))
            if self._radii is not None:
                self._take_pending()

    def _take_pending(self) -> None:
        X, adt = self._pending
        if X.shape != self._X.shape:
            raise ValueError(f"checkpoint forcing/scheme_marker_x has shape {X.shape}, these "
                             f"markers need {self._X.shape}")
        self._X[...], self._X_adt[...] = X, adt
        self._pending = None

    def _implicit(self) -> bool:
        fl = self.fluid_solver
        return fl is not None and fl.viscous != "explicit" and self.params.solver == "cg"

    def _apply_implicit(self, fields, state, adt, groups):
        """The marker system inside the implicit viscous solve (``marker_implicit``)."""
        return apply_implicit(self, fields, state, adt, groups)

    def apply(self, fields, state, adt, groups):
        if self._implicit():
            return self._apply_implicit(fields, state, adt, groups)
        g = self.grid
        n = len(state)
        force = np.zeros((n, 3))
        torque = np.zeros((n, 3))
        fp, tp = np.zeros((n, 3)), np.zeros((n, 3))
        nx = SUPPORT[self.params.kernel]
        if self.params.solver == "cg":
            k = self._stage
            warm = adt / self._X_adt[k] if self._X_adt[k] > 0.0 else 0.0
            for members in groups:
                force_markers_cg(*fields, members, state.velocity, state.angular_velocity,
                                 self.mk_start, self.mk_dir, self.mk_r, self.mk_dv, self.LOC,
                                 self.W, self.AFF, self.GMAP, self.dims, nx, g.cell_volume,
                                 self.params.tolerance, self.params.max_iterations,
                                 self._X[k], warm, fp, tp, self._iters,
                                 numba.get_num_threads())
                force[members] += fp[members]
                torque[members] += tp[members]
            self._X_adt[k] = adt
            self._to_walls(self._X[k])
            self.last_iterations = int(self._iters.max(initial=0))
            return self.rho_f * force / adt, self.rho_f * torque / adt
        xs = np.zeros((self.mk_r.size, 3))
        for _ in range(self.params.iterations):
            for members in groups:
                force_markers(*fields, members, state.velocity, state.angular_velocity,
                              self.mk_start, self.mk_dir, self.mk_r, self.mk_dv, self.IDX, self.W,
                              self.AFF, nx, g.cell_volume, fp, tp, xs)
                force[members] += fp[members]
                torque[members] += tp[members]
        self._to_walls(xs)
        return self.rho_f * force / adt, self.rho_f * torque / adt
