"""Linear-theory check of the core solver (the same cases the tests assert).

Gamma = 0 decay of single modes l = 2, 3, 4 on 412 and 800 vertices; Gamma = 1 growth of
l = 3..6 at dt and dt/2 with the Richardson value; the fastest degree from noise at Gamma = 0.5
(:func:`rates`).

:func:`permeation_rates`: the same cases with finite permeability L_p, against
sigma_l(L_p) = sigma_l zeta_l L_p / (1 + zeta_l L_p) (docs/formulation.md, "With permeability").

:func:`guard`: the measured rate of the l = 3 mode at Gamma = 0.5 against sigma dt for both
schemes, and the ``growth`` scene at dt = 0.1 against dt = 0.001, behind the accuracy guard
(docs/robustness.md, "Steps too long for the physics"), with the table between the dt-guard
markers of a page.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from membrane_fem import _backend  # noqa: F401

# isort: split

from membrane_fem import scene as sc
from membrane_fem.bench.common import replace_section
from membrane_fem.linear import mode_rate
from membrane_fem.simulation import Simulation
from membrane_fem.spectral import fit_rate, growth_rate_theory

GUARD_BEGIN, GUARD_END = "<!-- dt-guard:begin -->", "<!-- dt-guard:end -->"


def write(out: dict, path: Path) -> None:
    """The JSON table ``out`` to ``path``."""
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(out, indent=2) + "\n")
    print(f"wrote {path}")


def guard(out_path: Path, doc: Path | None) -> None:
    """The rate error against sigma dt behind the accuracy guard, and the growth scene at a
    step twenty times the guard's (JSON; with ``doc`` the table in that page)."""
    gamma, l = 0.5, 3
    th = float(growth_rate_theory(l, gamma))
    rates = []
    for x in (0.025, 0.05, 0.1, 0.2, 0.4, 1.0):
        for scheme in ("euler", "extrapolated"):
            n = max(2, round(2.0 / x))  # to t = 2 / sigma, the first quarter skipped
            r, _ = mode_rate(l, gamma, x / th, 412, n, max(1, n // 4), 1e-4,
                             dt_check=False, scheme=scheme)
            rates.append({"sigma_dt": x, "scheme": scheme, "dt": x / th, "rate": r,
                          "theory": th, "rel_error": r / th - 1})
            print(rates[-1], flush=True)
    growth = []
    for dt in (0.001, 0.1):
        s = sc.load("growth", {"time.dt": dt, "time.dt_check": False, "output.shapes": False})
        rows = Simulation(s).run(None, progress=False)
        growth.append({"dt": dt, "sigma_dt": dt * sc.reference_rate(0.5)[0], "t": rows[-1]["t"],
                       "D": rows[-1]["D"], "E_b": rows[-1]["E_b"]})
        print(growth[-1], flush=True)
    write({"mode": {"gamma": gamma, "l": l, "vertices": 412}, "rates": rates, "growth": growth,
           "limit": sc.DT_LIMIT}, out_path)
    if doc is not None:
        replace_section(doc, GUARD_BEGIN, GUARD_END, guard_table(rates, growth, th))
        print(f"wrote {doc}")


def guard_table(rates: list[dict], growth: list[dict], th: float) -> str:
    """The dt-guard section's Markdown tables."""
    by = {(r["sigma_dt"], r["scheme"]): r["rel_error"] for r in rates}
    lines = ["| σ₃Δt | Δt | rate error, `euler` | rate error, `extrapolated` |",
             "| --- | --- | --- | --- |"]
    lines += [f"| {x:g} | {x / th:.4g} | {100 * by[(x, 'euler')]:+.1f}% | "
              f"{100 * by[(x, 'extrapolated')]:+.2f}% |" for x in sorted({k[0] for k in by})]
    lines += ["", "| `growth` to t = 0.25 | σ_ref·Δt | D at the end | E_b at the end |",
              "| --- | --- | --- | --- |"]
    lines += [f"| Δt = {g['dt']:g} | {g['sigma_dt']:.3g} | {g['D']:.4g} | {g['E_b']:.6g} |"
              for g in growth]
    return "\n".join(lines)


def rates() -> dict:
    """The decay, growth and noise cases of the module docstring."""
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
    out["noise_gamma05"] = noise_rates()
    print(out["noise_gamma05"], flush=True)
    return out


def noise_rates() -> dict:
    """Every degree's rate from white noise at Gamma = 0.5 (412 vertices, half the slope of
    log S_l from t = 0.03) and the largest area drift."""
    s = sc.load({"gamma": 0.5, "mesh": {"vertices": 412},
                 "initial": {"kind": "noise", "amplitude": 1e-4, "seed": 7},
                 "analysis": {"spectrum_lmax": 6},
                 "time": {"dt": 1e-3, "t_end": 0.1}, "output": {"shapes": False}})
    rows = Simulation(s).run(None, progress=False)
    t = np.array([r["t"] for r in rows])
    sel = t >= 0.03
    out = {}
    for l in range(2, 7):
        r = 0.5 * fit_rate(t[sel], np.array([row[f"S_{l}"] for row in rows])[sel])
        out[str(l)] = {"rate": r, "theory": float(growth_rate_theory(l, 0.5))}
    out["max_area_drift"] = max(abs(r["area_drift"]) for r in rows)
    return out


def permeation_rates() -> dict:
    """Gamma = 0 decay (l = 2, 3; L_p = 0.1, 1) at |sigma| dt = 0.005 on 412 and 800 vertices
    and at dt/2 on 800; Gamma = 1 growth (l = 3, 4; L_p = 0.3, 3) at the core test's sigma dt,
    dt and dt/2 on 412 vertices with the Richardson value (tests/test_permeation.py)."""
    out = {"relaxation": [], "growth_gamma1": []}
    for L in (0.1, 1.0):
        for l in (2, 3):
            th = float(growth_rate_theory(l, 0.0, L))
            dt = 0.005 / abs(th)
            keys = {"membrane": {"permeability": L}}
            err = {str(nv): mode_rate(l, 0.0, dt, nv, 30, 5, **keys)[0] / th - 1
                   for nv in (412, 800)}
            err["800_half_dt"] = mode_rate(l, 0.0, dt / 2, 800, 60, 10, **keys)[0] / th - 1
            out["relaxation"].append({"l": l, "permeability": L, "dt": dt, "theory": th,
                                      "rel_error": err})
            print(out["relaxation"][-1], flush=True)
    for L in (0.3, 3.0):
        for l in (3, 4):
            th = float(growth_rate_theory(l, 1.0, L))
            dt = 4e-4 * float(growth_rate_theory(l, 1.0)) / th
            keys = {"membrane": {"permeability": L}}
            r1 = mode_rate(l, 1.0, dt, 412, 20, 3, 1e-3, **keys)[0]
            r2 = mode_rate(l, 1.0, dt / 2, 412, 40, 6, 1e-3, **keys)[0]
            rx = 2 * r2 - r1
            out["growth_gamma1"].append({"l": l, "permeability": L, "vertices": 412, "dt": dt,
                                         "theory": th, "rates": [r1, r2, rx],
                                         "rel_error": [r1 / th - 1, r2 / th - 1, rx / th - 1]})
            print(out["growth_gamma1"][-1], flush=True)
    return out


def main(out: Path, guard_doc: Path | None = None, *, guard_run: bool = False,
         permeation: bool = False) -> None:
    """``scripts/linear_rates.py``: the rates to ``out``, with ``permeation`` those with finite
    permeability, or with ``guard_run`` the guard's measurements (and its table in
    ``guard_doc``)."""
    if guard_run:
        guard(out, guard_doc)
    elif permeation:
        write(permeation_rates(), out)
    else:
        write(rates(), out)
