"""t_b against Gamma for several noise amplitudes, two meshes and no noise (Fig. 5, t_b part).

Linear theory (docs/analysis.md): the fastest mode grows as A_0 e^(sigma_max t), so
t_b = ln(A_c / A_0) / sigma_max + (nonlinear rest), with sigma_max ~ Gamma^2. Two sweeps that
differ only in A_0 then differ by sigma_max * (t_b(A_2) - t_b(A_1)) = ln(A_1 / A_2) at every
Gamma, whatever A_c(Gamma) is; the fitted exponent of t_b itself is -2 only once ln(1/A_0)
dominates the Gamma dependence of ln A_c.

Reads the JSON tables of ``scripts/sweep.py collect`` (``--sweeps "label=FILE;label=FILE..."``;
the first k must be the same mesh with the k amplitudes ``--amplitudes A1,...,Ak``) and writes
the two-panel figure and a JSON of the differences of consecutive amplitudes. With three
amplitudes it also records the prediction of the third sweep from the first two,
t_b(A3) = t_b(A2) + [t_b(A2) - t_b(A1)] ln(A2/A3) / ln(A1/A2), against what it measured.
Tables labelled "... no noise ..." (runs from the meshed sphere, ``initial.kind = sphere``) are
compared with each other: sigma_max * [t_b(3230) - t_b(800)] is how many more e-foldings the
finer mesh's own seed needs (docs/analysis.md); and each noisy sweep with the noise-free one of its
mesh: sigma_max * [t_b(no noise) - t_b(A)] is how many e-foldings the imposed noise leads the
mesh's own seed (``noise_lead_over_seed``).

Usage:
    ./mf python scripts/fig_tb.py [--sweeps ...] [--amplitudes 1e-3,1e-5,1e-7,1e-9] \\
        [--figure results/figures/timescales_tb.png] \\
        [--json results/benchmarks/timescales_tb_amplitude.json]
(the tracked files: ``--figure docs/figures/timescales_tb.png --json
docs/benchmarks/timescales_tb_amplitude.json``; the default ``--sweeps`` read docs/benchmarks)
"""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path

import numpy as np
from sweep import power_law  # scripts/ is the script's own directory

ROOT = Path(__file__).resolve().parents[1]
B = ROOT / "docs" / "benchmarks"
DEFAULT = ";".join([f"800 vertices A = 1e-3={B / 'timescales_tb_800.json'}",
                    f"800 vertices A = 1e-5={B / 'timescales_tb_800_a1e-5.json'}",
                    f"800 vertices A = 1e-7={B / 'timescales_tb_800_a1e-7.json'}",
                    f"800 vertices A = 1e-9 (paper's dt)={B / 'timescales_tb_800_a1e-9.json'}",
                    f"3230 vertices A = 1e-3 (paper's dt)={B / 'timescales_tb_3230.json'}",
                    f"3230 vertices A = 1e-7 (paper's dt)={B / 'timescales_tb_3230_a1e-7.json'}",
                    f"800 vertices, no noise (paper's dt)={B / 'timescales_tb_800_sphere.json'}",
                    f"3230 vertices, no noise (paper's dt)={B / 'timescales_tb_3230_sphere.json'}"])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sweeps", default=DEFAULT)
    ap.add_argument("--amplitudes", default="1e-3,1e-5,1e-7,1e-9")
    ap.add_argument("--figure", type=Path,
                    default=ROOT / "results" / "figures" / "timescales_tb.png")
    ap.add_argument("--json", type=Path,
                    default=ROOT / "results" / "benchmarks" / "timescales_tb_amplitude.json")
    args = ap.parse_args()
    sweeps = [item.rsplit("=", 1) for item in args.sweeps.split(";")]
    tables = {label: json.loads(Path(f).read_text()) for label, f in sweeps}
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (ax, bx) = plt.subplots(1, 2, figsize=(9, 3.6))
    for (label, table), marker in zip(tables.items(), "osd^vpXP", strict=False):
        pts = sorted((r["gamma"], r["t_b"]) for r in table["runs"] if r.get("t_b"))
        g, t = np.array(pts).T
        fit = table["fits"]["t_b"]
        if fit is None:  # fewer than three Gamma
            ax.loglog(g, t, marker, label=label)
            continue
        ax.loglog(g, t, marker, label=f"{label}: $\\Gamma^{{{fit['exponent']:.2f} \\pm "
                                      f"{fit['stderr']:.2f}}}$")
        ax.loglog(g, fit["prefactor"] * g ** fit["exponent"], "--", lw=0.8, color="0.5")
    gg = np.geomspace(0.5, 3, 20)
    ax.loglog(gg, 0.06 * gg ** -2.0, ":", color="k", label=r"$\Gamma^{-2}$")
    ax.set_xlabel(r"$\Gamma$")
    ax.set_ylabel(r"$t_b / t_c$")
    ax.legend(fontsize=6, loc="upper right")

    amps = [float(a) for a in args.amplitudes.split(",")]
    same_mesh = list(tables.items())[: len(amps)]
    by = [{r["gamma"]: r for r in t["runs"] if r.get("t_b")} for _, t in same_mesh]
    pairs = []
    for k in range(len(amps) - 1):
        (l1, _), (l2, _) = same_mesh[k], same_mesh[k + 1]
        common = sorted(set(by[k]) & set(by[k + 1]))
        diff = [{"gamma": g, "t_b_1": by[k][g]["t_b"], "t_b_2": by[k + 1][g]["t_b"],
                 "sigma_max": by[k][g]["sigma_max"],
                 "sigma_max_delta_t_b": by[k][g]["sigma_max"]
                 * (by[k + 1][g]["t_b"] - by[k][g]["t_b"])} for g in common]
        expected = math.log(amps[k] / amps[k + 1])
        pairs.append({"sweeps": [l1, l2], "amplitudes": amps[k: k + 2], "expected": expected,
                      "differences": diff})
        bx.plot(common, [d["sigma_max_delta_t_b"] for d in diff], "osd^"[k % 4] + "-",
                label=f"A = {amps[k]:g} to {amps[k + 1]:g}")
    expected = pairs[0]["expected"]
    bx.axhline(expected, color="k", ls=":", label=f"ln 100 = {expected:.2f}"
               if all(abs(p["expected"] - expected) < 1e-12 for p in pairs)
               else f"ln(A1/A2) = {expected:.2f}")
    bx.set_ylim(0, 1.5 * expected)
    bx.set_xlabel(r"$\Gamma$")
    bx.set_ylabel(r"$\sigma_{max}\,[t_b(A_{k+1}) - t_b(A_k)]$")
    bx.set_title(same_mesh[0][0].split(" A =")[0], fontsize=8)
    bx.legend(fontsize=7)
    prediction = None
    if len(amps) >= 3:
        ratio = math.log(amps[1] / amps[2]) / math.log(amps[0] / amps[1])
        common = sorted(set(by[0]) & set(by[1]) & set(by[2]))
        rows = [{"gamma": g, "predicted": by[1][g]["t_b"] + ratio * (by[1][g]["t_b"]
                                                                   - by[0][g]["t_b"]),
                 "measured": by[2][g]["t_b"]} for g in common]
        for r in rows:
            r["rel_error"] = r["measured"] / r["predicted"] - 1.0
        fit = power_law([r["gamma"] for r in rows], [r["predicted"] for r in rows])
        pred_fit = None if fit is None else fit["exponent"]
        prediction = {"of": same_mesh[2][0], "from": [same_mesh[0][0], same_mesh[1][0]],
                      "rows": rows, "predicted_exponent_on_these_gamma": pred_fit}
    seeds = None
    quiet = [(label, {r["gamma"]: r for r in t["runs"] if r.get("t_b")})
             for label, t in tables.items() if "no noise" in label]
    if len(quiet) == 2:
        (c_label, coarse), (f_label, fine) = quiet
        seeds = {"coarse": c_label, "fine": f_label, "rows": [
            {"gamma": g, "t_b_coarse": coarse[g]["t_b"], "t_b_fine": fine[g]["t_b"],
             "sigma_max_delta_t_b": coarse[g]["sigma_max"] * (fine[g]["t_b"] - coarse[g]["t_b"])}
            for g in sorted(set(coarse) & set(fine))]}
    # how far each amplitude leads its mesh's own seed: sigma_max * [t_b(no noise) - t_b(A)]
    # e-foldings (the imposed noise sets t_b where this is >~ 2)
    lead = []
    for label, t in tables.items():
        if " A = " not in label:
            continue
        mesh = label.split(" A =")[0]
        quiet_same = [q for q_label, q in quiet if q_label.split(",")[0] == mesh]
        if quiet_same:
            noisy = {r["gamma"]: r for r in t["runs"] if r.get("t_b")}
            lead.append({"sweep": label, "rows": [
                {"gamma": g, "sigma_max_lead": noisy[g]["sigma_max"]
                 * (quiet_same[0][g]["t_b"] - noisy[g]["t_b"])}
                for g in sorted(set(noisy) & set(quiet_same[0]))]})
    fig.tight_layout()
    args.figure.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(args.figure, dpi=150)
    out = {"sweeps": dict(sweeps), "amplitudes": amps, "pairs": pairs,
           "prediction": prediction, "mesh_seed": seeds, "noise_lead_over_seed": lead,
           "fits": {label: table["fits"]["t_b"] for label, table in tables.items()}}
    args.json.parent.mkdir(parents=True, exist_ok=True)
    args.json.write_text(json.dumps(out, indent=2) + "\n")
    print(json.dumps(out, indent=1))
    print(args.figure)


if __name__ == "__main__":
    main()
