"""The power budget of the instantaneous Onsager problem at every frame (the paper's Fig. 3
identity), written to ``budget.csv`` by :class:`InstantBudget` (``output.instant_budget``).

A step's row holds the powers along the step's velocity, which is linearly implicit in the
bending term: its residual D + dE_b + dE_p + dE_c - area_power is O(dt) (O(dt^2) with the
extrapolated scheme), a measure of time accuracy. The instantaneous problem at X^n, the same
forms with the bending force explicit and the exact constraint div_G v = 0, is solved here on a
solver of its own (the run's solver, its factorisations and its trajectory are untouched):
Onsager's principle makes its budget close to the linear solver's tolerance, a check of the
discretisation's consistency at every frame.
"""

from __future__ import annotations

from pathlib import Path

from membrane_fem import contact as mcontact
from membrane_fem.solver import MembraneSolver

COLUMNS = ["frame", "step", "t", "D", "dE_b", "dE_p", "dE_c", "residual", "residual_over_D"]
NAME = "budget.csv"


def instant_rates(model, solver: MembraneSolver):
    """D and the energies' rates of the instantaneous problem at the model's shape X^n, solved
    on ``solver`` (built on the model's mesh with ``implicit=False``)."""
    load = None
    if model.contact is not None:
        res = model.contact_result if model.contact_result is not None \
            else model.contact.evaluate()
        load = mcontact.load_vector(res.node_grad, solver.node_of_dof)
    solver.area_source.value = 0.0  # the exact constraint: no area-drift feedback
    solver.solve(load)
    return solver.rates()


class InstantBudget:
    """``budget.csv``: the instantaneous budget at every written frame.

    Args:
        folder: The run folder.
        keep: Frames already written and kept (a resume): later rows are dropped.
    """

    def __init__(self, folder: Path, keep: int = 0) -> None:
        self.path = Path(folder) / NAME
        self.solver: MembraneSolver | None = None
        self.keep = keep

    def _solver(self, run) -> MembraneSolver:
        if self.solver is None:
            s = run.scene
            self.solver = MembraneSolver(
                run.model.mesh, gamma=s["gamma"], dt=run.model.dt, implicit=False,
                curvature_degree=s["bending.curvature_degree"],
                quadrature_degree=s["solver.quadrature_degree"], assembly=s["solver.assembly"],
                reduced_volume=s["osmotic.reduced_volume"],
                permeability=s["membrane.permeability"])
            self.solver.volume0 = run.model.volume0
        return self.solver

    def _truncate(self, run, frames: int) -> None:
        if run.comm.rank != 0:
            return
        lines = self.path.read_text().splitlines() if self.path.is_file() else []
        kept = [ln for ln in lines[1:] if int(ln.split(",")[0]) < frames]
        self.path.write_text("\n".join([",".join(COLUMNS), *kept]) + "\n")

    def frame(self, run, frame) -> None:
        if self.keep is not None:
            self._truncate(run, self.keep)
            self.keep = None
        r = instant_rates(run.model, self._solver(run))
        if run.comm.rank == 0:
            values = [frame.index, frame.step, repr(float(frame.t)), *(repr(float(v)) for v in (
                r.D, r.dEb, r.dEp, r.dEc, r.residual, abs(r.residual) / r.D if r.D else 0.0))]
            with open(self.path, "a") as f:
                f.write(",".join(map(str, values)) + "\n")

    def rebuilt(self, run) -> None:
        self.solver = None  # a new mesh: a new solver on it

    def rollback(self, run, rows: int, frames: int) -> None:
        self._truncate(run, frames)
