"""Error-controlled steps against fixed steps on the collapse scene (issue: adaptive time steps).

    ./mf python scripts/bench_adaptive.py ADAPTIVE_RUN REFERENCE_RUN [REFERENCE_RUN ...]
        [--json docs/benchmarks/bench_adaptive.json] [--label NAME] [--figure FILE.png]

Each argument is a finished run folder (``./mf run collapse --out ...``). For every reference
the table gives steps, solves and wall time to the common end time, t_b, t_s (membrane_fem.
analysis), E_b at the end, and the largest relative E_b difference over the run (the adaptive
series interpolated onto the reference's times), against the adaptive run. The numbers come
from the runs' own ``timeseries.csv`` and ``status.json``; the JSON entry ``--label`` is
added to (or replaced in) the file, so several meshes share one table. ``--figure`` draws the
frame nearest to the common end time of every run side by side (whole shape and cut half).
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

from membrane_fem import analysis


def summary(folder: Path, t_end: float) -> dict:
    ts = analysis.read_timeseries(folder)
    status = json.loads((folder / "status.json").read_text())
    keep = ts["t"] <= t_end * (1 + 1e-9)
    reg = analysis.regimes({k: v[keep] for k, v in ts.items()})
    scene = (folder / "scene.toml").read_text()
    return {"folder": str(folder), "status": status["status"], "t_last": float(ts["t"][-1]),
            "steps_to_t_end": int(np.count_nonzero(keep)) - 1,
            "steps_total": status.get("steps"), "solves_total": status.get("solves"),
            "steps_rejected": status.get("steps_rejected"),
            "wall_seconds_total": status.get("wall_seconds"),
            "t_b": reg["t_b"], "t_s": reg["t_s_end"],
            "E_b_end": float(np.interp(t_end, ts["t"], ts["E_b"])),
            "dt_min": float(ts["dt"][keep].min()), "dt_max": float(ts["dt"][keep].max()),
            "scheme": "extrapolated" if 'scheme = "extrapolated"' in scene else "euler"}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("adaptive", type=Path)
    ap.add_argument("references", type=Path, nargs="+")
    ap.add_argument("--json", type=Path, default=Path("docs/benchmarks/bench_adaptive.json"))
    ap.add_argument("--label", default=None)
    ap.add_argument("--figure", type=Path, default=None)
    args = ap.parse_args()
    ad_ts = analysis.read_timeseries(args.adaptive)
    entries = []
    for ref in args.references:
        ref_ts = analysis.read_timeseries(ref)
        t_end = min(float(ad_ts["t"][-1]), float(ref_ts["t"][-1]))
        a, r = summary(args.adaptive, t_end), summary(ref, t_end)
        keep = ref_ts["t"] <= t_end
        eb = np.interp(ref_ts["t"][keep], ad_ts["t"], ad_ts["E_b"])
        rel = np.abs(eb / ref_ts["E_b"][keep] - 1.0)
        entry = {"t_end": t_end, "adaptive": a, "reference": r,
                 "step_ratio": r["steps_to_t_end"] / max(a["steps_to_t_end"], 1),
                 "t_b_rel_diff": (None if a["t_b"] is None or r["t_b"] is None
                                  else a["t_b"] / r["t_b"] - 1.0),
                 "t_s_rel_diff": (None if a["t_s"] is None or r["t_s"] is None
                                  else a["t_s"] / r["t_s"] - 1.0),
                 "E_b_end_rel_diff": a["E_b_end"] / r["E_b_end"] - 1.0,
                 "E_b_max_rel_diff": float(rel.max())}
        entries.append(entry)
        print(f"{ref}: t_end {t_end:.4g}, steps {r['steps_to_t_end']} -> "
              f"{a['steps_to_t_end']} ({entry['step_ratio']:.2f}x), t_b {r['t_b']} vs "
              f"{a['t_b']}, t_s {r['t_s']} vs {a['t_s']}, E_b(end) {r['E_b_end']:.4g} vs "
              f"{a['E_b_end']:.4g} ({100 * entry['E_b_end_rel_diff']:+.2f}%), max E_b diff "
              f"{100 * entry['E_b_max_rel_diff']:.2f}%")
    table = json.loads(args.json.read_text()) if args.json.exists() else {}
    table[args.label or args.adaptive.name] = entries
    args.json.parent.mkdir(parents=True, exist_ok=True)
    args.json.write_text(json.dumps(table, indent=2) + "\n")
    if args.figure:
        t_end = min(e["t_end"] for e in entries)
        end_shapes([args.adaptive, *args.references], t_end, args.figure)
    return 0


def end_shapes(runs: list[Path], t_end: float, figure: Path) -> None:
    """The frame nearest to ``t_end`` of each run, side by side, titled with its steps."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from PIL import Image

    from membrane_fem import pictures

    fig, axes = plt.subplots(1, len(runs), figsize=(3.4 * len(runs), 2.2), squeeze=False)
    for ax, run in zip(axes[0], runs, strict=True):
        frames = [pictures.load_frame(f) for f in pictures.frame_files(run)]
        k = int(np.argmin([abs(f["t"] - t_end) for f in frames]))
        png = run / "pictures" / f"end_{k:04d}.png"
        png.parent.mkdir(exist_ok=True)
        pictures.snapshot(frames[k], png, label=f"t = {frames[k]['t']:.3g}")
        ts = analysis.read_timeseries(run)
        keep = ts["t"] <= t_end * (1 + 1e-9)
        ax.imshow(Image.open(png))
        ax.set_axis_off()
        ax.set_title(f"{run.name}: {np.count_nonzero(keep) - 1} steps, "
                     f"$E_b$ = {np.interp(t_end, ts['t'], ts['E_b']):.1f}", fontsize=8)
    fig.tight_layout()
    figure.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(figure, dpi=150)


if __name__ == "__main__":
    sys.exit(main())
