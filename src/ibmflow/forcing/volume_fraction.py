"""Volume-fraction immersed boundary (Kajishima et al. 2001; the seed's method, eqs. 59–71).

Each node carries the solid volume fraction alpha of its control volume; the composite velocity
is relaxed to U = (1 - alpha) u_f + alpha u_s (59), u_s = u_p + omega x r (60), i.e. the forcing
f = alpha (u_s - U_hat) / dt (63), added after the projection in eq. 68 and before it here by
default (below). The particle moves by the volume integral of that forcing (70)–(71) plus the
change of the fluid momentum in its volume (see ibmflow.forcing.base). No interpolation kernel
is needed.

Applied as written in every Runge–Kutta stage, the relaxation compounds: a node of fraction alpha
keeps (1 - alpha)^m of its slip after m stages, so the smaller dt, the more of each partly solid
node turns solid, and the effective sphere grows with 1/dt (a settling sphere ran 4.9 % slower at a
quarter of the step). Here the relaxation has a fixed rate instead: over a stage of length a dt
the slip is multiplied by (1 - alpha)^(a dt / tau), tau = ``relaxation_time``, which is eq. 63
exactly when a dt = tau. The default tau = h^2 / 24 nu puts a fixed sphere's Stokes drag on a
cubic array within 0.5 % of Zick & Homsy (1982) at 16 cells per diameter (2.7 % at 8), and the
drag then moves by 0.23 % from the explicit limit to a quarter of it. Fully solid nodes
(alpha = 1) take the rigid velocity in every stage at any dt.

Relaxed after the stage's increment, a partly solid node's steady slip still depends on dt
(R a dt e^-x / (1 - e^-x), x = lambda a dt): the observed order of a settling sphere was 0.64.
By default the relaxation and the increment are integrated together, the exponential Euler step
of ibmflow.forcing.relaxation, whose steady slip does not contain dt. Relaxed after the
projection, the next stage's projection removes the relaxation's divergence, an increment that
does not scale with dt, and the steady state moves with dt again (a sheared suspension's mu_r by
1.6 % from the limit to a quarter of it). By default the predicted velocity is relaxed and then
projected, with the last pressure in the predictor (Uhlmann 2005): the pressure takes up the
relaxation's divergence, the field stays solenoidal, and the steady answers no longer depend on
dt (the same mu_r within 0.03 %; a cubic array's drag to six digits).
"""

from __future__ import annotations

from typing import Annotated, Literal

import numpy as np
from pydantic import Field

from ibmflow.config.base import Time
from ibmflow.forcing.base import CouplingParams, ForcingScheme
from ibmflow.forcing.relaxation import (FROM_FIELDS, FROM_GATHERED, SPLIT, gather_runs,
                                       open_rates, relax_runs)
from ibmflow.forcing.solid import flat
from ibmflow.fluid.timestepper import RK3_STAGE_UNITS
from ibmflow.workspace import Workspace


class VolumeFraction(ForcingScheme):
    stage = "post_projection"
    margin = 2

    class Params(CouplingParams):
        kind: Literal["volume_fraction"] = "volume_fraction"
        relaxation_time: Annotated[Time, Field(gt=0)] | Literal["auto"] = Field(
            "auto", description="tau of the fixed-rate relaxation of partly solid nodes: the "
                                "slip is multiplied by (1 - alpha)^(dt / tau) (auto: h^2 / 24 nu)")
        relaxation_update: Literal["exponential", "split"] = Field(
            "exponential", description="exponential: the relaxation and the stage's increment "
            "integrated together (exponential Euler), the steady slip independent of dt; split: "
            "relaxed after the increment (first order in dt; docs/forcing.md)")
        relaxation_stage: Literal["predicted", "projected"] = Field(
            "predicted", description="predicted: relax the predicted velocity, then project "
            "(the pressure carries the relaxation's divergence; steady answers independent of "
            "dt); projected: relax after the projection, as seed eq. 68 (docs/forcing.md)")

    def __init__(self, params, grid, rho_f: float):
        super().__init__(params, grid, rho_f)
        if params.relaxation_stage == "predicted":
            self.stage = "pre_projection"

    def set_fluid(self, nu: float) -> None:
        super().set_fluid(nu)
        self.work = Workspace()
        h = min(self.grid.spacing)
        p = self.params.relaxation_time
        self.tau = h * h / (24.0 * nu) if p == "auto" else float(p)

    def update_geometry(self, state, origin, solid, B) -> None:
        self.solid = solid
        self._rate = self.work.take("rate", solid.nodes)
        p = self.params
        self._mode = SPLIT if p.relaxation_update == "split" else (
            FROM_FIELDS if p.relaxation_stage == "predicted" else FROM_GATHERED)
        self._logs = self.work.take("logs", solid.nodes if self._mode != SPLIT else 0)
        self._before = self.work.take("before", solid.nodes if self._mode == FROM_GATHERED
                                      else 0)
        self._unit = None

    def before_stage(self, fields) -> None:
        """The velocity at the stage's start, for the exponential step. Relaxed before the
        projection, the forcing acts on the predicted velocity while the start's fields are
        still intact, so they are read in place; after it, they are gathered first."""
        views, shape = flat(fields)
        self._start = views
        if self._mode == FROM_GATHERED:
            sr = self.solid
            gather_runs(*views, shape, (len(sr.rstart) - 1) // 3, sr.rstart, sr.runs, self._before)

    def begin_stage(self, stage: int, adt: float) -> None:
        """(1 - alpha)^(adt / tau) per node from one expm1 per node and step: the RK3 stages are
        8, 2 and 5 fifteenths of dt, so each stage raises the step's unit rate to its power."""
        units = RK3_STAGE_UNITS[stage]
        if self._unit is not None and abs(adt / units - self._unit) <= 1e-9 * self._unit:
            self._power = units  # this step's rates, or the last step's on a kept geometry
            return
        # the step's first stage, or stages outside that split: this stage's own rate
        self._unit = adt / units if stage == 0 else None
        self._power = units if stage == 0 else 1
        open_rates(self.solid.frac, (adt / self._power) / self.tau, self._rate, self._logs)

    def apply(self, fields, state, adt, groups):
        g, sr = self.grid, self.solid
        n = len(state)
        force = np.zeros((n, 3))
        torque = np.zeros((n, 3))
        fp, tp = np.zeros((n, 3)), np.zeros((n, 3))
        args = (state.velocity, state.angular_velocity, state.position, sr.origin,
                np.array(g.spacing), sr.rstart, sr.runs, self._rate, self._logs, self._power,
                self._mode, self._before, *self._start, g.cell_volume, fp, tp)
        views, shape = flat(fields)
        for members in groups:  # e^-x = (1 - alpha)^(adt / tau) per node
            relax_runs(*views, shape, members, *args)
            force[members] = fp[members]
            torque[members] = tp[members]
        return self.rho_f * force / adt, self.rho_f * torque / adt
