"""The GrainLearning example recovers f_e = 2/D_ref on the regular rod (DESIGN §10: exact for a
regular lattice), a small instance of the example (24 runs)."""

import pathlib

import pytest

import bemdem

# sklearn (under GrainLearning) warns about numpy deprecations it has not caught up with.
pytestmark = pytest.mark.filterwarnings("ignore::DeprecationWarning")

pytest.importorskip("grainlearning", reason="GrainLearning is not installed (pip install grainlearning): its example is not tested")

import calibrate_grainlearning as example  # noqa: E402

ROD = pathlib.Path(__file__).resolve().parents[3] / "data" / "cases" / "rod-dem.toml"


def test_grainlearning_recovers_f_e_of_the_regular_rod_within_one_percent():
    case = bemdem.Case.load(ROD)
    d_ref = case.get("packing.d_ref")
    mean, cv, best, runs, _ = example.calibration(
        case, None, "tip", [("contact.f_e", 60.0, 100.0)], samples=8, iterations=3, every=5, threads=None, seed=1, quiet=True
    )
    assert runs == 24
    assert abs(mean[0] - 2.0 / d_ref) < 0.01 * (2.0 / d_ref), mean
    assert 0.0 < cv[0] < 0.02, cv


def test_the_example_refuses_a_probe_the_case_does_not_have():
    with pytest.raises(SystemExit, match="no probe"):
        example.calibration(bemdem.Case.load(ROD), None, "nowhere", [("contact.f_e", 60.0, 100.0)], 4, 1, 5, None, 1, quiet=True)
