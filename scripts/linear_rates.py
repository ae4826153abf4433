"""Linear-theory check of the core solver (writes JSON; the same cases the tests assert).

Gamma = 0 decay of single modes l = 2, 3, 4 on 412 and 800 vertices; Gamma = 1 growth of
l = 3..6 at dt and dt/2 with the Richardson value; the fastest degree from noise at Gamma = 0.5.

Usage: ./mf python scripts/linear_rates.py [--out docs/benchmarks/linear_rates.json]
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from membrane_fem import _backend  # noqa: F401
from membrane_fem import scene as sc
from membrane_fem.run import Simulation
from membrane_fem.spectral import fit_rate, growth_rate_theory


def mode_rate(l, gamma, dt, vertices, nsteps, skip, amplitude):
    s = sc.load({"gamma": gamma, "mesh": {"vertices": vertices},
                 "initial": {"kind": "mode", "l": l, "amplitude": amplitude},
                 "time": {"dt": dt, "t_end": dt * nsteps}, "output": {"shapes": False}})
    rows = Simulation(s).run(None, progress=False)
    t = np.array([r["t"] for r in rows])[skip:]
    a = np.array([r["mode_amplitude"] for r in rows])[skip:]
    res = max(abs(r["residual"]) / r["D"] for r in rows[skip:])
    return fit_rate(t, a), res


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--out", type=Path, default=Path("docs/benchmarks/linear_rates.json"))
    args = ap.parse_args()
    out = {"relaxation": [], "growth_gamma1": [], "noise_gamma05": {}}
    for l, dt in ((2, 1e-3), (3, 2.5e-4), (4, 1e-4)):
        th = float(growth_rate_theory(l, 0.0))
        for nv in (412, 800):
            r, _ = mode_rate(l, 0.0, dt, nv, 30, 5, 1e-4)
            out["relaxation"].append({"l": l, "dt": dt, "vertices": nv, "rate": r, "theory": th,
                                      "rel_error": r / th - 1})
            print(out["relaxation"][-1], flush=True)
    for l in (3, 4, 5, 6):
        th = float(growth_rate_theory(l, 1.0))
        r1, res1 = mode_rate(l, 1.0, 4e-4, 412, 20, 3, 1e-3)
        r2, res2 = mode_rate(l, 1.0, 2e-4, 412, 40, 6, 1e-3)
        rx = 2 * r2 - r1
        out["growth_gamma1"].append({"l": l, "vertices": 412, "theory": th,
                                     "rate_dt4e-4": r1, "rate_dt2e-4": r2, "richardson": rx,
                                     "rel_error": [r1 / th - 1, r2 / th - 1, rx / th - 1]})
        print(out["growth_gamma1"][-1], flush=True)
    s = sc.load({"gamma": 0.5, "mesh": {"vertices": 412},
                 "initial": {"kind": "noise", "amplitude": 1e-4, "seed": 7},
                 "analysis": {"spectrum_lmax": 6},
                 "time": {"dt": 1e-3, "t_end": 0.1}, "output": {"shapes": False}})
    rows = Simulation(s).run(None, progress=False)
    t = np.array([r["t"] for r in rows])
    sel = t >= 0.03
    for l in range(2, 7):
        r = 0.5 * fit_rate(t[sel], np.array([row[f"S_{l}"] for row in rows])[sel])
        out["noise_gamma05"][str(l)] = {"rate": r, "theory": float(growth_rate_theory(l, 0.5))}
    out["noise_gamma05"]["max_area_drift"] = max(abs(r["area_drift"]) for r in rows)
    print(out["noise_gamma05"], flush=True)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(out, indent=2) + "\n")
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
