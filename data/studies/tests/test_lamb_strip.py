"""A small instance of data/studies/lamb-strip.py (issue 14's free-surface reference): its
Laplace/Fourier solution and Durbin inversion give, under the strip's centre and before its
edges are heard, the 1D plane wave u_z = p0 t / (rho c_p), exact there."""

import importlib.util
import pathlib

import pytest

np = pytest.importorskip("numpy")
pytest.importorskip("scipy", reason="scipy is not installed: the Lamb reference is not tested")

SCRIPT = pathlib.Path(__file__).resolve().parents[1] / "lamb-strip.py"


def load():
    spec = importlib.util.spec_from_file_location("lamb_strip", SCRIPT)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


class Serial:
    """What `histories` needs of a process pool, in this process."""

    map = staticmethod(lambda f, items: list(map(f, items)))


def test_lamb_strip_inversion_gives_the_plane_wave_under_the_centre_before_the_edges_are_heard():
    lamb = load()
    t = np.linspace(0.005, 0.9 * lamb.A / lamb.CP, 5)
    uz = lamb.histories([0.0], t, 150, 0.25, Serial())[0.0][0]
    plane = lamb.P0 * t / (lamb.RHO * lamb.CP)
    assert np.abs(uz - plane).max() < 1e-3 * plane.max()
