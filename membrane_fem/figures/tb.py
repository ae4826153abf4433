"""t_b against Gamma for several noise amplitudes, two meshes and no noise (Fig. 5, t_b part).

Linear theory (docs/analysis.md): the fastest mode grows as A_0 e^(sigma_max t), so
t_b = ln(A_c / A_0) / sigma_max + (nonlinear rest), with sigma_max ~ Gamma^2. Two sweeps that
differ only in A_0 then differ by sigma_max * (t_b(A_2) - t_b(A_1)) = ln(A_1 / A_2) at every
Gamma, whatever A_c(Gamma) is; the fitted exponent of t_b itself is -2 only once ln(1/A_0)
dominates the Gamma dependence of ln A_c.

Reads the JSON tables of ``scripts/sweep.py collect`` (labelled; the first k must be the same
mesh with the k amplitudes given) and writes the two-panel figure and a JSON of the differences
of consecutive amplitudes. With three amplitudes it also records the prediction of the third
sweep from the first two, t_b(A3) = t_b(A2) + [t_b(A2) - t_b(A1)] ln(A2/A3) / ln(A1/A2),
against what it measured. Tables labelled "... no noise ..." (runs from the meshed sphere,
``initial.kind = sphere``) are compared with each other: sigma_max * [t_b(3230) - t_b(800)] is
how many more e-foldings the finer mesh's own seed needs (docs/analysis.md); and each noisy
sweep with the noise-free one of its mesh: sigma_max * [t_b(no noise) - t_b(A)] is how many
e-foldings the imposed noise leads the mesh's own seed (``noise_lead_over_seed``).
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np

from membrane_fem.analysis.fits import power_law

ROOT = Path(__file__).resolve().parents[2]
B = ROOT / "docs" / "benchmarks"
#: The tracked sweeps, "label=FILE;label=FILE...": four amplitudes on 800 vertices first.
DEFAULT = ";".join([f"800 vertices A = 1e-3={B / 'timescales_tb_800.json'}",
                    f"800 vertices A = 1e-5={B / 'timescales_tb_800_a1e-5.json'}",
                    f"800 vertices A = 1e-7={B / 'timescales_tb_800_a1e-7.json'}",
                    f"800 vertices A = 1e-9 (paper's dt)={B / 'timescales_tb_800_a1e-9.json'}",
                    f"3230 vertices A = 1e-3 (paper's dt)={B / 'timescales_tb_3230.json'}",
                    f"3230 vertices A = 1e-7 (paper's dt)={B / 'timescales_tb_3230_a1e-7.json'}",
                    f"800 vertices, no noise (paper's dt)={B / 'timescales_tb_800_sphere.json'}",
                    f"3230 vertices, no noise (paper's dt)={B / 'timescales_tb_3230_sphere.json'}"])


def by_gamma(table: dict) -> dict[float, dict]:
    """A sweep's runs that reached t_b, by Gamma."""
    return {r["gamma"]: r for r in table["runs"] if r.get("t_b")}


def draw_tables(ax, tables: dict[str, dict]) -> None:
    """Left panel: every sweep's t_b with its fit, and Gamma^-2."""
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


def amplitude_pairs(bx, same_mesh: list, by: list[dict], amps: list[float]) -> list[dict]:
    """Right panel: sigma_max [t_b(A_{k+1}) - t_b(A_k)] of consecutive amplitudes against
    ln(A_k / A_{k+1}); returns the pairs."""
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
    return pairs


def prediction(same_mesh: list, by: list[dict], amps: list[float]) -> dict | None:
    """The third amplitude's t_b predicted from the first two, against the measured one."""
    if len(amps) < 3:
        return None
    ratio = math.log(amps[1] / amps[2]) / math.log(amps[0] / amps[1])
    common = sorted(set(by[0]) & set(by[1]) & set(by[2]))
    rows = [{"gamma": g, "predicted": by[1][g]["t_b"] + ratio * (by[1][g]["t_b"]
                                                               - by[0][g]["t_b"]),
             "measured": by[2][g]["t_b"]} for g in common]
    for r in rows:
        r["rel_error"] = r["measured"] / r["predicted"] - 1.0
    fit = power_law([r["gamma"] for r in rows], [r["predicted"] for r in rows])
    return {"of": same_mesh[2][0], "from": [same_mesh[0][0], same_mesh[1][0]], "rows": rows,
            "predicted_exponent_on_these_gamma": None if fit is None else fit["exponent"]}


def mesh_seed(quiet: list[tuple[str, dict]]) -> dict | None:
    """sigma_max [t_b(fine) - t_b(coarse)] of the two noise-free sweeps."""
    if len(quiet) != 2:
        return None
    (c_label, coarse), (f_label, fine) = quiet
    return {"coarse": c_label, "fine": f_label, "rows": [
        {"gamma": g, "t_b_coarse": coarse[g]["t_b"], "t_b_fine": fine[g]["t_b"],
         "sigma_max_delta_t_b": coarse[g]["sigma_max"] * (fine[g]["t_b"] - coarse[g]["t_b"])}
        for g in sorted(set(coarse) & set(fine))]}


def noise_lead(tables: dict[str, dict], quiet: list[tuple[str, dict]]) -> list[dict]:
    """How far each amplitude leads its mesh's own seed: sigma_max [t_b(no noise) - t_b(A)]
    e-foldings (the imposed noise sets t_b where this is >~ 2)."""
    lead = []
    for label, t in tables.items():
        if " A = " not in label:
            continue
        mesh = label.split(" A =")[0]
        quiet_same = [q for q_label, q in quiet if q_label.split(",")[0] == mesh]
        if quiet_same:
            noisy = by_gamma(t)
            lead.append({"sweep": label, "rows": [
                {"gamma": g, "sigma_max_lead": noisy[g]["sigma_max"]
                 * (quiet_same[0][g]["t_b"] - noisy[g]["t_b"])}
                for g in sorted(set(noisy) & set(quiet_same[0]))]})
    return lead


def main(sweeps_spec: str, amplitudes: str, figure_path: Path, json_path: Path) -> None:
    """``scripts/fig_tb.py``: the figure and the JSON of the sweeps ``label=FILE;...``."""
    sweeps = [item.rsplit("=", 1) for item in sweeps_spec.split(";")]
    tables = {label: json.loads(Path(f).read_text()) for label, f in sweeps}
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (ax, bx) = plt.subplots(1, 2, figsize=(9, 3.6))
    draw_tables(ax, tables)
    amps = [float(a) for a in amplitudes.split(",")]
    same_mesh = list(tables.items())[: len(amps)]
    by = [by_gamma(t) for _, t in same_mesh]
    pairs = amplitude_pairs(bx, same_mesh, by, amps)
    quiet = [(label, by_gamma(t)) for label, t in tables.items() if "no noise" in label]
    fig.tight_layout()
    figure_path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(figure_path, dpi=150)
    out = {"sweeps": dict(sweeps), "amplitudes": amps, "pairs": pairs,
           "prediction": prediction(same_mesh, by, amps), "mesh_seed": mesh_seed(quiet),
           "noise_lead_over_seed": noise_lead(tables, quiet),
           "fits": {label: table["fits"]["t_b"] for label, table in tables.items()}}
    json_path.parent.mkdir(parents=True, exist_ok=True)
    json_path.write_text(json.dumps(out, indent=2) + "\n")
    print(json.dumps(out, indent=1))
    print(figure_path)
