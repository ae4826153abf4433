"""Off-screen pictures of a run: pyvista snapshots and an mp4 movie from ``frames/NNNN.npz``.

Each frame file holds the P2 node coordinates ``x``, the cells in input numbering, ``t`` and
``step`` (written by ``membrane-fem run``). P2 cells are drawn as their four flat sub-triangles
through the edge nodes. A snapshot shows the whole vesicle and, beside it, the half behind a
cutting plane through the centroid (normal to the middle principal axis of the shape), which
shows invaginations. Lengths in R; the camera is the same for every frame of a run.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from membrane_fem.analysis import frame_files as _frame_files
from membrane_fem.intersect import flat_triangles


def frame_files(run: str | Path) -> list[Path]:
    """The frame files of a run folder, in order (:func:`membrane_fem.analysis.frame_files`)."""
    files = _frame_files(run)
    if not files:
        raise FileNotFoundError(f"{run}: no frames/NNNN.npz (run with output.snapshots = true)")
    return files


def load_frame(path: str | Path) -> dict:
    with np.load(path) as d:
        return {"x": d["x"], "cells": d["cells"], "t": float(d["t"]), "step": int(d["step"])}


def polydata(x: np.ndarray, cells: np.ndarray):
    """A pyvista PolyData of the flat (sub-)triangles."""
    import pyvista as pv

    tri = flat_triangles(cells)
    faces = np.hstack([np.full((len(tri), 1), 3), tri]).ravel()
    return pv.PolyData(np.asarray(x, dtype=float), faces)


def cut_normal(x: np.ndarray) -> np.ndarray:
    """Unit normal of the cutting plane: the middle principal axis of the nodes, so that the
    plane holds the least and the largest axis (the symmetry axis of an oblate cup or discocyte,
    or of a prolate shape, lies in the plane)."""
    c = x - x.mean(axis=0)
    w, v = np.linalg.eigh(c.T @ c)
    return v[:, 1]


def _plotter(size: tuple[int, int]):
    import pyvista as pv

    pv.OFF_SCREEN = True
    p = pv.Plotter(off_screen=True, shape=(1, 2), window_size=size, border=False)
    p.set_background("white")
    return p


def _draw(p, frame: dict, normal: np.ndarray, label: str) -> None:
    surf = polydata(frame["x"], frame["cells"])
    centre = frame["x"].mean(axis=0)
    style = dict(color="#d9a05b", smooth_shading=True, specular=0.3, show_edges=False)
    p.subplot(0, 0)
    p.add_mesh(surf, **style)
    p.add_text(label, font_size=12, color="black")
    p.subplot(0, 1)
    half = surf.clip(normal=normal, origin=centre, invert=True)
    p.add_mesh(half, **style)
    p.add_mesh(half.extract_feature_edges(boundary_edges=True, feature_edges=False,
                                          manifold_edges=False), color="black", line_width=2)
    p.add_text("cut", font_size=10, color="black")


def _camera(p, normal: np.ndarray, centre: np.ndarray, scale: float) -> None:
    for col, side in ((0, -1.0), (1, 1.0)):  # the cut half is seen from the cutting plane
        p.subplot(0, col)
        p.camera.focal_point = centre
        p.camera.position = centre + side * 4.0 * scale * normal
        p.camera.up = np.cross(normal, [1.0, 0.0, 0.0]) if abs(normal[0]) < 0.9 else [0, 0, 1]
        p.camera.parallel_projection = True
        p.camera.parallel_scale = 1.2 * scale


def snapshot(frame: dict, file: str | Path, *, label: str = "",
             size: tuple[int, int] = (1000, 500)) -> Path:
    """One frame to a PNG (whole surface and the cut half)."""
    normal = cut_normal(frame["x"])
    p = _plotter(size)
    _draw(p, frame, normal, label or f"t = {frame['t']:.4g}")
    _camera(p, normal, frame["x"].mean(axis=0), float(np.abs(frame["x"]).max()))
    p.screenshot(str(file))
    p.close()
    return Path(file)


def movie(files: list[Path], file: str | Path, *, fps: int = 12, label: str = "",
          size: tuple[int, int] = (1000, 500)) -> Path:
    """All frames to an mp4 (imageio-ffmpeg); the camera follows the first frame's axes."""
    import imageio.v2 as imageio

    first = load_frame(files[0])
    normal = cut_normal(first["x"])
    scale = float(np.abs(first["x"]).max())
    with imageio.get_writer(str(file), fps=fps, macro_block_size=1) as out:
        for f in files:
            fr = load_frame(f)
            p = _plotter(size)
            _draw(p, fr, normal, f"{label}t = {fr['t']:.4g}")
            _camera(p, normal, fr["x"].mean(axis=0), scale)
            out.append_data(p.screenshot(return_img=True))
            p.close()
    return Path(file)
