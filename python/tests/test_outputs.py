"""The crack network of the fracture case as ParaView reads it (VTK's own XML readers), and
the new frame data through the package."""

import csv

import numpy as np
import pytest

import bemdem
from conftest import CASES

FRACTURE = CASES / "cavity-fracture.toml"


@pytest.fixture(scope="module")
def fracture(tmp_path_factory):
    out = tmp_path_factory.mktemp("fracture") / "run"
    # 0.15 s of the 1.2 s case: the pulse has cracked the wall (about 260 bonds).
    result = bemdem.run(FRACTURE, set={"time.duration": 0.15, "output.frames": 5}, out=out)
    return result, out


def test_broken_bonds_agree_in_the_result_the_summary_and_the_csv(fracture):
    result, out = fracture
    total = result.summary["broken_bonds"]["total"]
    assert total > 100 and total == result.summary["run"]["broken_bonds"]
    assert len(result.broken_bonds["i"]) == total
    with open(out / "broken_bonds.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    assert len(rows) == total
    assert [int(r["i"]) for r in rows] == list(result.broken_bonds["i"])
    back = bemdem.read_results(out)
    for key in ["i", "j", "step", "mode"]:
        assert list(back.broken_bonds[key]) == list(result.broken_bonds[key]), key
    assert np.array_equal(back.frames.stress, result.frames.stress)
    assert np.array_equal(back.probe_stress["A"], result.probe_stress["A"])
    assert result.frames.stress.shape == (6, len(result.frames.radius), 4)


def test_paraview_reads_the_particles_and_the_bond_network(fracture):
    vtk = pytest.importorskip("vtk", reason="the vtk Python package is not installed (pip install vtk)")
    from vtk.util.numpy_support import vtk_to_numpy

    result, out = fracture
    last = len(result.frames) - 1

    def read(name):
        reader = vtk.vtkXMLPolyDataReader()
        reader.SetFileName(str(out / "frames" / name))
        reader.Update()
        assert reader.GetErrorCode() == 0, name
        return reader.GetOutput()

    particles = read(f"frame_{last:05d}.vtp")
    assert particles.GetNumberOfPoints() == len(result.frames.radius)
    assert particles.GetNumberOfVerts() == len(result.frames.radius)
    pd = particles.GetPointData()
    names = {pd.GetArrayName(k) for k in range(pd.GetNumberOfArrays())}
    assert {"id", "radius", "velocity", "rotation", "angular_velocity", "force", "stress", "damage"} <= names
    assert np.array_equal(vtk_to_numpy(pd.GetArray("damage")), result.frames.damage[last])
    stress = vtk_to_numpy(pd.GetArray("stress")).reshape(-1, 3, 3)
    assert np.array_equal(stress[:, 0, 0], result.frames.stress[last][:, 0])

    bonds = read(f"bonds_{last:05d}.vtp")
    state = vtk_to_numpy(bonds.GetCellData().GetArray("state"))
    assert (state == 1).sum() == result.summary["broken_bonds"]["total"]
    assert bonds.GetNumberOfLines() == len(state)
    mode = vtk_to_numpy(bonds.GetCellData().GetArray("break_mode"))
    assert set(np.unique(mode[state == 1])) <= {1, 2} and set(np.unique(mode[state != 1])) == {0}
    # The collections list every frame.
    for pvd in ["frames.pvd", "bonds.pvd"]:
        text = (out / pvd).read_text()
        assert text.count("<DataSet") == len(result.frames)
