"""What a tangential redistribution pass does to the discrete energies (docs/robustness.md).

From a run's checkpoint (a run with ``mesh.redistribute``), takes ``N`` steps of ``DT`` with the
run's scheme and redistribution rule (its ``time.tolerance`` decides the pass's fraction; the
step length is fixed here, the error control is not applied) and writes, per step, the changes
of E_b, E_p and E_c over the flow step and over the redistribution pass that follows it. A
tangential mesh motion leaves the continuous surface unchanged, so what a pass changes is the
discretisation's share of the energies.

Usage:
    ./mf python scripts/redistribution_energy.py RUN [--dt 1e-4] [--steps 6]
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
from mpi4py import MPI

from membrane_fem.simulation import from_checkpoint


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("run", type=Path)
    ap.add_argument("--dt", type=float, default=1e-4)
    ap.add_argument("--steps", type=int, default=6)
    args = ap.parse_args()
    comm = MPI.COMM_WORLD
    sim = from_checkpoint(args.run, comm=comm)
    step, t = sim.state.step, sim.state.t
    model = sim.model
    if model.redistribution is None:
        raise SystemExit(f"{args.run}: mesh.redistribute is off in this run")

    def energies() -> np.ndarray:
        sim.solver.update_curvature()
        e = sim.solver.energies()
        ec = sim.contact.evaluate().energy if sim.contact is not None else 0.0
        return np.array([e["E_b"], e["E_p"], ec])

    say = print if comm.rank == 0 else (lambda *a, **k: None)
    say("      t       dt   flow: dE_b     dE_p     dE_c   pass: dE_b     dE_p     dE_c"
        "   pass move")
    flow, passes = np.zeros(3), np.zeros(3)
    for _ in range(args.steps):
        e0 = energies()
        dt, solves = sim.solve(args.dt, step, t)
        x_step = model.positions()
        sim.advance(dt, solves, step, t)
        e1 = energies()
        model.redistribute(x_step, dissipated=float("inf"))  # measure every pass: no gate
        e2 = energies()
        flow += e1 - e0
        passes += e2 - e1
        say(f"{t:.5f} {dt:.2e} " + " ".join(f"{v:+.2e}" for v in e1 - e0) + "  "
            + " ".join(f"{v:+.2e}" for v in e2 - e1) + f"  {model.redistribution_move:.2e}")
        step, t = step + 1, t + dt
    say("total             " + " ".join(f"{v:+.2e}" for v in flow) + "  "
        + " ".join(f"{v:+.2e}" for v in passes))


if __name__ == "__main__":
    main()
