"""Snapshots (PNG) and a movie (mp4) of a run from its frames/NNNN.npz files (off-screen).

Usage:
    ./mf python scripts/render.py RUN [--frames last|all|0,10,20] [--out DIR] [--movie FILE.mp4]

PNG files go to DIR (default RUN/pictures) as frame_NNNN.png; --movie writes every frame.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from membrane_fem import pictures


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("run", type=Path)
    ap.add_argument("--frames", default="last", help="last, all, or comma-separated indices")
    ap.add_argument("--out", type=Path, default=None)
    ap.add_argument("--movie", type=Path, default=None)
    ap.add_argument("--fps", type=int, default=12)
    args = ap.parse_args()
    files = pictures.frame_files(args.run)
    if args.frames == "last":
        chosen = [files[-1]]
    elif args.frames == "all":
        chosen = files
    else:
        chosen = [files[int(i)] for i in args.frames.split(",")]
    out = args.out or args.run / "pictures"
    out.mkdir(parents=True, exist_ok=True)
    for f in chosen:
        png = pictures.snapshot(pictures.load_frame(f), out / f"frame_{f.stem}.png")
        print(png)
    if args.movie:
        print(pictures.movie(files, args.movie, fps=args.fps))


if __name__ == "__main__":
    main()
