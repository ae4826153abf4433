"""Where E_c's change over a step comes from: the force's power, pairs crossing r_c, subdivision.

From a run's checkpoint, takes ``N`` steps of ``DT`` (the run's scheme, no error control, no
redistribution; the move limit may shorten a step, and the dt column shows what was used; the
state X^{n+1} is solved twice, once for the power at the end of step n and once to start step
n+1) and splits each step's change of E_c (docs/analysis.md, "The budget in
integral form"):

- ``power``: -<f_c, v> dt, the power of the applied (frozen-normal) contact force over the step,
  the trapezoid of the values at both ends;
- ``pairs``: E_c(X^{n+1}) with X^n's subdivision, pairs detected afresh, minus E_c(X^{n+1}) with
  X^n's subdivision and pairs held: the pairs that crossed r_c;
- ``levels``: the fresh E_c(X^{n+1}) minus the one with X^n's subdivision: faces that changed
  level;
- ``rest``: what is left, E_c's dependence on the normals and weights that the frozen force
  leaves out (plus the time error of the trapezoid).

Usage:
    ./mf python scripts/contact_jumps.py RUN [--dt 2e-5] [--steps 8]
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
    ap.add_argument("--dt", type=float, default=2e-5)
    ap.add_argument("--steps", type=int, default=8)
    args = ap.parse_args()
    comm = MPI.COMM_WORLD
    sim = from_checkpoint(args.run, {"time.tolerance": 0.0, "mesh.redistribute": False}, comm)
    step, t = sim.state.step, sim.state.t
    if sim.contact is None:
        raise SystemExit(f"{args.run}: contact is off in this run")
    c = sim.contact
    total = np.zeros(5)
    say = print if comm.rank == 0 else (lambda *a, **k: None)
    say("      t       dt  change    power    pairs   levels     rest  flagged faces")
    for _ in range(args.steps):
        e0 = c.evaluate().energy
        held = c.held()
        flagged0 = comm.allreduce(sum(int(f.sum()) for f in held.flags), op=MPI.SUM)
        dt, solves = sim.solve(args.dt, step, t)
        row0 = sim.model.observe(step, t, dt)
        sim.advance(dt, solves, step, t)
        e_held = c.evaluate(hold=held).energy
        e_flags = c.evaluate(flags=held.flags).energy
        e1 = c.evaluate().energy
        flagged1 = comm.allreduce(sum(int(f.sum()) for f in c.held().flags), op=MPI.SUM)
        # the force's power at X^{n+1}: the next step's first solve
        dt1, _ = sim.solve(args.dt, step + 1, t + dt)
        row1 = sim.model.observe(step + 1, t + dt, dt1)
        power = 0.5 * (row0["dE_c"] + row1["dE_c"]) * dt
        parts = np.array([e1 - e0, power, e_flags - e_held, e1 - e_flags, 0.0])
        parts[4] = parts[0] - parts[1:4].sum()
        total += parts
        say(f"{t:.5f} {dt:.2e} " + " ".join(f"{v:+.1e}" for v in parts)
            + f"  {flagged0} -> {flagged1}")
        step, t = step + 1, t + dt
    say("total             " + " ".join(f"{v:+.1e}" for v in total))


if __name__ == "__main__":
    main()
