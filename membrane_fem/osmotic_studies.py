"""The studies beyond the paper: collapse with trapped solute (arrest over a (Gamma, v*) grid)
and with finite permeability (t_b against L_p).

Both run resumable job folders through :func:`membrane_fem.sweep.run` (one ``gamma_<G>``
folder per Gamma under ``DIR/vstar_<v*>`` or ``DIR/Lp_<L_p>``), so a cluster job array can take
one folder per task, and read them back into JSON tables and figures:

    arrest_run(scene, gammas, v_stars, out, ...)      -> DIR/vstar_<v>/gamma_<G>
    arrest_collect(out)                                -> final V/V_0, reduced volume, [p], ...
    permeation_run(scene, gamma, permeabilities, out) -> DIR/Lp_<L>/gamma_<G>
    permeation_collect(out)                            -> t_b(L_p) against the linear theory

Units R = kappa_b = mu = 1; L_p in R^2 / mu (docs/formulation.md, "Trapped solute and
permeability").
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from membrane_fem import analysis, spectral, sweep
from membrane_fem.analysis.series import status_of
from membrane_fem.pictures import cut_normal, frame_files, load_frame, polydata

#: The volume is arrested once it stays within this fraction of V_0 of its final value.
ARREST_BAND = 0.01


def vstar_folder(out: Path, v_star: float) -> Path:
    return Path(out) / f"vstar_{v_star:g}"


def permeability_folder(out: Path, permeability: float) -> Path:
    return Path(out) / ("Lp_inf" if math.isinf(permeability) else f"Lp_{permeability:g}")


def arrest_run(scene: str, gammas: list[float], v_stars: list[float], out: Path, *,
               t_end_scale: float | None, sets: list[str] | None = None,
               ranks: int = 1) -> int:
    """Every (Gamma, v*) run of the grid (finished folders skipped, others resumed)."""
    worst = 0
    for v in v_stars:
        worst = max(worst, sweep.run(scene, gammas, vstar_folder(out, v), ranks=ranks,
                                     t_end_scale=t_end_scale,
                                     sets=[f"osmotic.reduced_volume={v:g}", *(sets or [])]))
    return worst


def permeation_run(scene: str, gamma: float, permeabilities: list[float], out: Path, *,
                   sets: list[str] | None = None, ranks: int = 1) -> int:
    """Every L_p's run to first contact (t_b) at one Gamma."""
    worst = 0
    for L in permeabilities:
        keys = [f"membrane.permeability={'inf' if math.isinf(L) else f'{L:g}'}",
                "time.stop_at_contact=true", *(sets or [])]
        worst = max(worst, sweep.run(scene, [gamma], permeability_folder(out, L), ranks=ranks,
                                     sets=keys))
    return worst


def free_energy(ts: dict[str, np.ndarray]) -> np.ndarray:
    """F = E_b + E_p + E_c of every row."""
    return ts["E_b"] + ts["E_p"] + ts.get("E_c", 0.0 * ts["E_b"])


def _rises(F: np.ndarray, ts: dict[str, np.ndarray]) -> dict:
    """How far an energy series rises: the steps with a rise, the largest rise against the
    energy that step dissipates (D dt, the scheme's own measure) and against |F| (the round-off
    of F is ~1e-13 |F|: membrane_fem.model.ENERGY_ROUNDOFF), and all rises against the whole
    decrease."""
    dF = np.diff(F)
    dissipated = ts["D"][:-1] * ts["dt"][1:]
    rise = np.maximum(dF, 0.0)
    k = int(np.argmax(rise / np.maximum(dissipated, 1e-300)))
    return {"start": float(F[0]), "end": float(F[-1]),
            "steps_with_a_rise": int(np.count_nonzero(dF > 0)), "steps": len(dF),
            "max_rise_over_step_dissipation": float(rise[k] / dissipated[k]) if rise[k] else 0.0,
            "max_rise_t": float(ts["t"][k + 1]),
            "largest_rise_over_F": float(rise.max() / max(abs(F).max(), 1e-300)),
            "rises_over_decrease": float(rise.sum() / max(F[0] - F[-1], 1e-300))}


def energy_record(ts: dict[str, np.ndarray]) -> dict:
    """The rises of F = E_b + E_p + E_c and of G = E_b + E_p + W_c, W_c the work of the contact
    force (the rows' contact power dE_c = -<F_c, v> integrated by the trapezoidal rule). The
    contact force is not the exact gradient of E_c (docs/analysis.md, "The budget in integral
    form"), so G is the energy the dynamics dissipates; ``contact_energy_over_work`` is the
    median of Delta E_c / Delta W_c over the steps where F rises."""
    F = free_energy(ts)
    if len(F) < 2:
        return {"F": {"start": float(F[0]), "end": float(F[-1]), "steps": 0}}
    dc = ts.get("dE_c", np.zeros_like(F))
    work = np.concatenate([[0.0], np.cumsum(0.5 * (dc[:-1] + dc[1:]) * ts["dt"][1:])])
    G = ts["E_b"] + ts["E_p"] + work
    out = {"F": _rises(F, ts), "G": _rises(G, ts)}
    up = np.flatnonzero(np.diff(F) > 0)
    dw = np.diff(work)[up]
    ok = dw != 0
    out["contact_energy_over_work"] = (float(np.median(np.diff(ts["E_c"])[up][ok] / dw[ok]))
                                       if ok.any() and "E_c" in ts else None)
    return out


def arrest_row(folder: Path, v_star: float) -> dict:
    """One run of the grid: where its volume and shape ended and when it arrested."""
    g = float(folder.name[6:])
    row = {"gamma": g, "v_star": v_star, "folder": str(folder), "status": status_of(folder)}
    if not (folder / "timeseries.csv").exists():
        return row
    ts = analysis.read_timeseries(folder)
    t, vol, area = ts["t"], ts["volume"], ts["area"]
    v0 = vol[0]
    ratio = vol / v0
    reduced = 6.0 * math.sqrt(math.pi) * vol / area**1.5
    outside = np.flatnonzero(np.abs(ratio - ratio[-1]) > ARREST_BAND)
    t_arrest = float(t[outside[-1] + 1]) if len(outside) and outside[-1] + 1 < len(t) else None
    tenth = np.flatnonzero(t >= 0.9 * t[-1])[0]
    p0 = 16.0 * math.pi * g
    row.update({
        "t_end": float(t[-1]), "steps": int(ts["step"][-1]),
        "volume_ratio_end": float(ratio[-1]), "volume_ratio_min": float(ratio.min()),
        "reduced_volume_start": float(reduced[0]), "reduced_volume_end": float(reduced[-1]),
        "pressure_ratio_end": float(ts["pressure_jump"][-1] / p0),
        "pressure_end": float(ts["pressure_jump"][-1]),
        "D_end": float(ts["D"][-1]), "D_max": float(ts["D"].max()),
        "volume_change_last_tenth": float(ratio[-1] - ratio[tenth]),
        "t_arrest": t_arrest, "t_b": analysis.buckling_time(ts),
        "contact_at_end": bool(ts.get("contact_flagged", np.zeros(1))[-1] > 0),
        "free_energy": energy_record(ts)})
    return row


def arrest_collect(out: Path) -> dict:
    """The table of every ``vstar_*/gamma_*`` folder of ``out``."""
    rows = []
    for vdir in sorted(Path(out).glob("vstar_*"), key=lambda p: float(p.name[6:])):
        for folder in sorted(vdir.glob("gamma_*"), key=lambda p: float(p.name[6:])):
            rows.append(arrest_row(folder, float(vdir.name[6:])))
    return {"runs": rows, "arrest_band": ARREST_BAND}


def permeation_collect(out: Path) -> dict:
    """t_b of every ``Lp_*`` folder against the linear theory (with the same e-foldings
    sigma_max t_b as the impermeable run, t_b(L_p) = t_b(inf) sigma_max(inf) / sigma_max(L_p)) and
    against one effective drag zeta of the whole collapse to contact,
    t_b(L_p) = t_b(inf) (1 + 1 / (zeta L_p)) (``effective_drag``, fitted); each run's share of
    the dissipation that is hydraulic, int D_h dt / int D dt, beside the 1 / (1 + zeta L_p) of
    that model."""
    rows = []
    for d in Path(out).glob("Lp_*"):
        L = math.inf if d.name == "Lp_inf" else float(d.name[3:])
        for folder in d.glob("gamma_*"):
            g = float(folder.name[6:])
            row = {"permeability": L, "gamma": g, "folder": str(folder),
                   "status": status_of(folder)}
            if (folder / "timeseries.csv").exists():
                ts = analysis.read_timeseries(folder)
                row["t_b"] = analysis.buckling_time(ts)
                row["steps"] = int(ts["step"][-1])
                if "D_hydraulic" in ts and len(ts["t"]) > 1:  # trapezoidal integrals to the end
                    row["hydraulic_fraction"] = float(np.trapezoid(ts["D_hydraulic"], ts["t"])
                                                      / np.trapezoid(ts["D"], ts["t"]))
            row["sigma_max"], row["l_max"] = spectral.fastest_rate(g, L)
            rows.append(row)
    rows.sort(key=lambda r: r["permeability"])
    ref = next((r for r in rows if math.isinf(r["permeability"]) and r.get("t_b")), None)
    for r in rows:
        r["zeta_l_max"] = float(spectral.viscous_drag(r["l_max"]))
        if ref is not None:
            r["t_b_theory"] = ref["t_b"] * ref["sigma_max"] / r["sigma_max"]
            if r.get("t_b"):
                r["t_b_over_theory"] = r["t_b"] / r["t_b_theory"]
    # one effective drag for the whole collapse to contact: t_b = t_b(inf) (1 + 1/(zeta L_p)),
    # fitted with slope -1 in log(t_b / t_b(inf) - 1) against log L_p, and the free slope
    crossover, effective = None, None
    if ref is not None:
        crossover = 1.0 / float(spectral.viscous_drag(ref["l_max"]))
        pts = [(r["permeability"], r["t_b"] / ref["t_b"] - 1.0) for r in rows
               if r.get("t_b") and math.isfinite(r["permeability"]) and r["t_b"] > ref["t_b"]]
        if len(pts) >= 2:
            L, excess = np.log([p[0] for p in pts]), np.log([p[1] for p in pts])
            zeta = float(np.exp(-np.mean(excess + L)))
            slope, _ = np.polyfit(L, excess, 1)
            effective = {"zeta": zeta, "crossover_permeability": 1.0 / zeta,
                         "free_slope": float(slope), "points": len(pts)}
            for r in rows:
                if math.isfinite(r["permeability"]):
                    r["t_b_effective_drag"] = ref["t_b"] * (1.0 + 1.0 / (zeta * r["permeability"]))
                    r["hydraulic_fraction_effective_drag"] = 1.0 / (1.0 + zeta * r["permeability"])
    for r in rows:  # strict JSON has no infinity
        if math.isinf(r["permeability"]):
            r["permeability"] = "inf"
    return {"runs": rows, "crossover_permeability": crossover, "effective_drag": effective}


def arrest_figure(table: dict, path: Path, shapes: Path | None = None) -> None:
    """V(t)/V_0 of every run (log time; dashed: v*); with ``shapes``, a pyvista grid of the
    final shapes (rows v*, columns Gamma, each with its cut half)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    runs = [r for r in table["runs"] if "volume_ratio_end" in r]
    vs = sorted({r["v_star"] for r in runs})
    gs = sorted({r["gamma"] for r in runs})
    colours = {v: f"C{i}" for i, v in enumerate(vs)}
    styles = dict(zip(gs, ["-", "--", ":", "-."], strict=False))
    fig, ax = plt.subplots(figsize=(6.0, 4.0))
    for r in runs:
        ts = analysis.read_timeseries(r["folder"])
        ax.semilogx(ts["t"][1:], ts["volume"][1:] / ts["volume"][0], styles[r["gamma"]],
                    color=colours[r["v_star"]], lw=1.2,
                    label=f"$\\Gamma$ = {r['gamma']:g}, $v^*$ = {r['v_star']:g}")
    for v in vs:
        ax.axhline(v, color=colours[v], lw=0.6, ls=(0, (1, 3)))
    ax.set_xlabel(r"$t / t_c$")
    ax.set_ylabel(r"$V / V_0$")
    ax.legend(fontsize=7, ncol=len(vs), loc="lower left")
    fig.tight_layout()
    fig.savefig(path, dpi=130)
    plt.close(fig)
    if shapes is not None:
        shapes_figure(runs, gs, vs, shapes)


def shapes_figure(runs: list[dict], gs: list[float], vs: list[float], path: Path) -> None:
    """The final shape of each run, rows v*, columns Gamma, whole and cut."""
    import pyvista as pv

    pv.OFF_SCREEN = True
    p = pv.Plotter(off_screen=True, shape=(len(vs), 2 * len(gs)),
                   window_size=(360 * 2 * len(gs), 340 * len(vs)), border=False)
    p.set_background("white")
    style = dict(color="#d9a05b", smooth_shading=True, specular=0.3)
    frames = {r["folder"]: load_frame(frame_files(r["folder"])[-1]) for r in runs}
    # one scale for every panel: the longest half-length, with a margin (panels are 360 x 340)
    reach = max(float(np.abs(f["x"] - f["x"].mean(axis=0)).max()) for f in frames.values())
    for r in runs:
        i, j = vs.index(r["v_star"]), gs.index(r["gamma"])
        frame = frames[r["folder"]]
        surf = polydata(frame["x"], frame["cells"])
        centre = frame["x"].mean(axis=0)
        c = frame["x"] - centre
        axes = np.linalg.eigh(c.T @ c)[1]  # short, middle, long principal axes
        normal = cut_normal(frame["x"])  # the middle axis: the plane holds the long and short
        half = surf.clip(normal=normal, origin=centre, invert=True)
        outline = half.extract_feature_edges(boundary_edges=True, feature_edges=False,
                                             manifold_edges=False)
        for k, mesh in enumerate((surf, half)):
            p.subplot(i, 2 * j + k)
            p.add_mesh(mesh, **style)
            if k == 1:
                p.add_mesh(outline, color="black", line_width=2)
            else:
                p.add_text(f"G={r['gamma']:g} v*={r['v_star']:g}\nV/V0={r['volume_ratio_end']:.3f}"
                           f" t={frame['t']:.3g}", font_size=9, color="black")
            side = -1.0 if k == 0 else 1.0  # the cut half is seen from the cutting plane
            p.camera.focal_point = centre
            p.camera.position = centre + side * 4.0 * normal
            p.camera.up = axes[:, 0]  # the long axis horizontal
            p.camera.parallel_projection = True
            p.camera.parallel_scale = 1.1 * reach * 340 / 360
    p.screenshot(str(path))
    p.close()


def permeation_figure(table: dict, path: Path) -> None:
    """t_b against L_p: the runs, the linear-theory prediction, the one-drag model with its
    viscous and hydraulic limits and the crossover."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    runs = [r for r in table["runs"] if r.get("t_b")]
    ref = next((r for r in runs if math.isinf(float(r["permeability"]))), None)
    finite = [r for r in runs if math.isfinite(float(r["permeability"]))]
    fig, ax = plt.subplots(figsize=(5.0, 3.8))
    L = np.array([float(r["permeability"]) for r in finite])
    ax.loglog(L, [r["t_b"] for r in finite], "o", label="measured (first contact)")
    if ref is not None:
        g = ref["gamma"]
        ll = np.geomspace(L.min() / 2, L.max() * 2, 60)
        theory = [ref["t_b"] * ref["sigma_max"] / spectral.fastest_rate(g, x)[0] for x in ll]
        ax.loglog(ll, theory, "-", color="0.3", lw=1,
                  label=r"linear theory $t_b(\infty)\,\sigma_{max}(\infty)/\sigma_{max}(L_p)$")
        ax.axhline(ref["t_b"], color="C1", lw=0.8, ls="--",
                   label=f"impermeable limit $t_b$ = {ref['t_b']:.4g}")
        eff = table.get("effective_drag")
        if eff:
            z = eff["zeta"]
            ax.loglog(ll, ref["t_b"] * (1.0 + 1.0 / (z * ll)), "--", color="C3", lw=1,
                      label=f"one drag: $t_b(\\infty)(1 + 1/(\\zeta L_p))$, $\\zeta$ = {z:.2f}")
            ax.loglog(ll, ref["t_b"] / (z * ll), ":", color="C2", lw=1,
                      label=r"hydraulic limit $t_b(\infty)/(\zeta L_p)$")
            ax.axvline(1.0 / z, color="0.6", lw=0.6)
            ax.set_title(f"$\\Gamma$ = {g:g}: crossover $L_p = 1/\\zeta$ = {1.0 / z:.2f} "
                         "$R^2/\\mu$", fontsize=9)
    ax.set_xlabel(r"$L_p\ /\ (R^2/\mu)$")
    ax.set_ylabel(r"$t_b / t_c$")
    ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=130)
    plt.close(fig)
