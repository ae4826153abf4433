"""Mesh convergence of folding: the neck's narrowing on several meshes, for one Gamma and seed.

Reads the run summaries that ``scripts/fig_folding.py`` writes (its JSON keeps each run's neck
radius per frame, so runs whose folders are gone still count) and compares, per case, the same
run on several meshes: t_b, t_cup, the times at which the neck's final narrowing passes fixed
radii (``--radii``; linear interpolation between the two frames around the crossing, in the
last stretch before t_f in which the neck stays below the radius, as ``fig_folding``'s t_0.3),
and t_f (the neck at the mesh's own resolution h); a run that has not reached t_f gives
the crossings it has made so far. With three meshes it also gives the observed
order p and the extrapolated value t* of each time from t(h) = t* + c h^p (three-point
Richardson with the meshes' own h; only when the differences shrink and keep their sign).

Usage (each RUN is CASE,VERTICES,JSON,FOLDER: a label, the mesh's vertex count, a fig_folding
JSON and the run's folder as recorded in it):
    ./mf python scripts/tf_mesh.py RUN [RUN ...] [--radii 0.4,0.3,0.2,0.15] \\
        [--figure docs/figures/tf_mesh.png] [--json docs/benchmarks/tf_mesh.json]
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).parent))
from fig_folding import final_narrowing, neck_radii  # noqa: E402  (the same final narrowing)

ROOT = Path(__file__).resolve().parents[1]


def crossing(run: dict, r0: float) -> float | None:
    """The time the neck's final narrowing passes ``r0`` (None: it never gets below ``r0``).

    The final narrowing is the last stretch before t_f, or before the last frame for a run that
    has not reached t_f (one still running, or stopped: its crossings so far)."""
    t, r = np.array(run["neck"]["t"]), neck_radii(run["neck"])
    k = final_narrowing(t, r, t[-1] if run["t_f"] is None else run["t_f"], r0)
    if k is None:
        return None
    if k == 0 or not np.isfinite(r[k - 1]):
        return float(t[k])
    return float(np.interp(r0, [r[k], r[k - 1]], [t[k], t[k - 1]]))


def richardson(h: list[float], v: list[float]) -> dict | None:
    """t* and p of v = t* + c h^p through three (h, v), h decreasing; None if not convergent."""
    if len(h) != 3 or any(x is None for x in v):
        return None
    d1, d2 = v[0] - v[1], v[1] - v[2]
    if d1 == 0 or d2 == 0 or (d1 > 0) != (d2 > 0) or abs(d2) >= abs(d1):
        return None
    # solve (h0^p - h1^p) / (h1^p - h2^p) = d1 / d2 for p by bisection (exact for h ratios unequal)
    def f(p: float) -> float:
        return (h[0] ** p - h[1] ** p) / (h[1] ** p - h[2] ** p) - d1 / d2

    lo, hi = 0.05, 12.0
    if f(lo) * f(hi) > 0:
        return None
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if f(lo) * f(mid) > 0 else (lo, mid)
    p = 0.5 * (lo + hi)
    c = d2 / (h[1] ** p - h[2] ** p)
    return {"order": p, "extrapolated": v[2] - c * h[2] ** p,
            "error_finest": c * h[2] ** p}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("runs", nargs="+", help="CASE,VERTICES,JSON,FOLDER")
    ap.add_argument("--radii", default="0.4,0.3,0.2,0.15")
    ap.add_argument("--figure", type=Path, default=ROOT / "docs" / "figures" / "tf_mesh.png")
    ap.add_argument("--json", type=Path, default=ROOT / "docs" / "benchmarks" / "tf_mesh.json")
    args = ap.parse_args()
    radii = [float(v) for v in args.radii.split(",")]
    cases: dict[str, list[dict]] = {}
    loaded: dict[str, dict] = {}
    for spec in args.runs:
        try:
            case, vertices, path, folder = spec.split(",")
        except ValueError:
            raise SystemExit(f"tf_mesh: {spec!r} is not CASE,VERTICES,JSON,FOLDER") from None
        if path not in loaded:
            loaded[path] = json.loads(Path(path).read_text())
        found = [r for r in loaded[path]["runs"] if r["folder"] == folder]
        if not found:
            raise SystemExit(f"tf_mesh: {path} has no run {folder!r}")
        run = found[0]
        times = {f"t_neck_{r0:g}": crossing(run, r0) for r0 in radii}
        cases.setdefault(case, []).append({
            "vertices": int(vertices), "json": path, "folder": folder, "gamma": run["gamma"],
            "seed": run.get("seed"), "h": run["h_last"], "single_neck": run["single_neck"],
            "t_b": run["t_b"], "t_cup": run["t_cup"], **times, "t_f": run["t_f"],
            "neck": run["neck"]})
    keys = ["t_b", "t_cup"] + [f"t_neck_{r0:g}" for r0 in radii] + ["t_f"]
    out = {}
    for case, runs in cases.items():
        runs.sort(key=lambda r: r["vertices"])
        conv = {}
        if len(runs) == 3:
            h = [r["h"] for r in runs]
            conv = {k: richardson(h, [r[k] for r in runs]) for k in keys}
        out[case] = {"runs": runs, "richardson": conv}
        print(f"{case}:")
        for r in runs:
            print(f"  {r['vertices']:5d} vertices (h {r['h']:.4f}): " + ", ".join(
                f"{k} {r[k]:.4f}" if r[k] is not None else f"{k} -" for k in keys))
        for k, c in conv.items():
            if c:
                print(f"  {k}: order {c['order']:.2f}, extrapolated {c['extrapolated']:.4f}, "
                      f"finest mesh off by {c['error_finest']:+.4f}")
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, len(out), figsize=(5.5 * len(out), 4.2), squeeze=False)
    for ax, (case, o) in zip(axes[0], out.items(), strict=True):
        for k, r in enumerate(o["runs"]):
            t = np.array(r["neck"]["t"])
            rn = neck_radii(r["neck"])
            ax.plot(t, rn, ".-", ms=3, lw=0.8, color=f"C{k}",
                    label=f"{r['vertices']} vertices (h = {r['h']:.3f})")
            ax.axhline(r["h"], ls=":", lw=0.8, color=f"C{k}")
            if r["t_f"]:
                ax.plot([r["t_f"]], [r["h"]], "*", ms=11, color=f"C{k}")
        for r0 in radii:
            ax.axhline(r0, color="0.8", lw=0.5, zorder=0)
        ax.set_ylim(0, 1)
        ax.set_xlabel("t / t_c")
        ax.set_ylabel("neck radius / R")
        ax.set_title(f"{case}: neck radius, h (dotted), t_f (star)", fontsize=9)
        ax.legend(fontsize=8)
    fig.tight_layout()
    args.figure.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(args.figure, dpi=130)
    for o in out.values():
        for r in o["runs"]:
            del r["neck"]  # it is in the JSON it came from
    args.json.parent.mkdir(parents=True, exist_ok=True)
    args.json.write_text(json.dumps({"radii": radii, "cases": out}, indent=1) + "\n")


if __name__ == "__main__":
    main()
