"""Cross-sections of a collapsing vesicle without and with self-contact (the paper's Fig. 4).

Reads the ``frames/NNNN.npz`` snapshots and ``frames.csv`` of two run folders and draws, for a
few common times, the intersection of the surface with one plane through the centroid that
contains the collapse axis (the principal axis of least extent of the contact run's last drawn
frame) as red curves; intersecting frames are marked.
"""

from __future__ import annotations

import csv
from pathlib import Path

import numpy as np

from membrane_fem.intersect import flat_triangles


def load_frames(run: Path) -> list[dict]:
    """The snapshot frames of a run that exist: time, step, file, intersecting pairs."""
    with open(run / "frames.csv") as f:
        rows = list(csv.DictReader(f))
    out = []
    for r in rows:
        path = run / "frames" / f"{int(r['frame']):04d}.npz"
        if path.exists():
            out.append({"t": float(r["t"]), "step": int(r["step"]), "path": path,
                        "intersections": int(r["self_intersections"])})
    if not out:
        raise SystemExit(f"{run}: no frames/NNNN.npz snapshots (output.snapshots = true?)")
    return out


def section(x: np.ndarray, cells: np.ndarray, origin: np.ndarray, normal: np.ndarray):
    """Segments (k, 2, 3) where the flat sub-triangles cross the plane (origin, normal)."""
    tri = flat_triangles(cells)
    p = x[tri]
    d = (p - origin) @ normal
    segs = []
    for a, b, c in ((0, 1, 2), (1, 2, 0), (2, 0, 1)):
        # vertex a alone on one side: the crossing points on edges (a,b) and (a,c)
        alone = (np.sign(d[:, a]) != np.sign(d[:, b])) & (np.sign(d[:, b]) == np.sign(d[:, c]))
        alone &= d[:, a] != 0
        if not np.any(alone):
            continue
        pa, pb, pc = p[alone, a], p[alone, b], p[alone, c]
        da, db, dc = d[alone, a], d[alone, b], d[alone, c]
        q1 = pa + (da / (da - db))[:, None] * (pb - pa)
        q2 = pa + (da / (da - dc))[:, None] * (pc - pa)
        segs.append(np.stack([q1, q2], axis=1))
    return np.concatenate(segs) if segs else np.zeros((0, 2, 3))


def frame_axes(x: np.ndarray):
    """Centroid and principal axes of the nodes, by increasing extent."""
    c = x.mean(axis=0)
    w, v = np.linalg.eigh(np.cov((x - c).T))
    return c, v[:, 0], v[:, 1], v[:, 2]  # centroid; least, middle, largest extent


def main(without: Path, with_: Path, times: list[float] | None, out: Path) -> None:
    """``scripts/contact_sections.py``: the sections of both runs at ``times`` (default: four,
    from 0.6 of the common end time to it)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    runs = {"without contact": load_frames(without), "with contact": load_frames(with_)}
    t_last = min(fr[-1]["t"] for fr in runs.values())
    times = times or list(np.linspace(0.6 * t_last, t_last, 4))
    fig, axes = plt.subplots(len(times), 2, figsize=(6.4, 3.0 * len(times)), squeeze=False)
    # one plane for both runs: through the collapse axis of the contact run's last drawn frame
    ref = min(runs["with contact"], key=lambda f: abs(f["t"] - times[-1]))
    c, e_small, e_mid, e_large = frame_axes(np.load(ref["path"])["x"])
    for col, (label, frames) in enumerate(runs.items()):
        for row, t in enumerate(times):
            fr = min(frames, key=lambda f: abs(f["t"] - t))
            data = np.load(fr["path"])
            x, cells = data["x"], data["cells"]
            centre = x.mean(axis=0)
            segs = section(x, cells, centre, e_mid)
            ax = axes[row, col]
            u = (segs - centre) @ e_large
            v = (segs - centre) @ e_small
            for k in range(len(segs)):
                ax.plot(u[k], v[k], color="tab:red", lw=1.2)
            ax.set_aspect("equal")
            ax.set_xlim(-1.25, 1.25)
            ax.set_ylim(-1.25, 1.25)
            ax.set_xticks([])
            ax.set_yticks([])
            mark = f", {fr['intersections']} crossing pairs" if fr["intersections"] > 0 else ""
            ax.set_title(f"{label}: t = {fr['t']:.4f}{mark}", fontsize=8)
    fig.suptitle("Cross-sections through the collapse axis (red: membrane)", fontsize=9)
    fig.tight_layout()
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=150)
    print(f"wrote {out}")

