"""Off-screen pictures (membrane_fem/pictures.py): a snapshot shows the surface and its cut
half, a movie is written from the frames of a run folder."""

import numpy as np
import pytest

from membrane_fem import pictures
from meshes.sphere import sphere_arrays


@pytest.fixture(scope="module")
def run_folder(tmp_path_factory):
    folder = tmp_path_factory.mktemp("run")
    (folder / "frames").mkdir()
    x, cells = sphere_arrays(200, 2)
    for k, squash in enumerate((1.0, 0.6)):
        np.savez(folder / "frames" / f"{k:04d}.npz", x=x * [1.0, 1.0, squash], cells=cells,
                 t=0.01 * k, step=10 * k)
    return folder


def test_snapshot_draws_both_halves(run_folder, tmp_path):
    files = pictures.frame_files(run_folder)
    png = pictures.snapshot(pictures.load_frame(files[1]), tmp_path / "a.png", size=(400, 200))
    import imageio.v2 as imageio

    img = np.asarray(imageio.imread(png))[..., :3].astype(float)
    left, right = img[:, :200], img[:, 200:]
    for half in (left, right):  # some of each half is surface, not white background
        assert (half.sum(axis=2) < 700).mean() > 0.1


def test_movie_and_missing_frames(run_folder, tmp_path):
    mp4 = pictures.movie(pictures.frame_files(run_folder), tmp_path / "m.mp4", size=(320, 160))
    assert mp4.stat().st_size > 1000
    with pytest.raises(FileNotFoundError, match="frames"):
        pictures.frame_files(tmp_path)


def test_cut_plane_holds_the_symmetry_axis():
    x, _ = sphere_arrays(200, 2)
    n = pictures.cut_normal(x * [1.0, 1.0, 0.5])  # oblate about z: the plane must contain z
    assert abs(n[2]) < 1e-2
