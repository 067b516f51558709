#!/usr/bin/env python3
"""The Gmsh meshes of the cases in data/cases (issue 14): run with the `gmsh` Python package
(pip install gmsh) from this folder. Each boundary is a closed loop of curves with a Physical
Curve name: the names are the case's boundary names (`load.boundary`), and a loop named
"interface" is the outer boundary of a coupled case's DEM region.

  cavity-r1.msh, cavity-r1-binary.msh: the paper's cavity, a circle of radius 1 m named "inner",
      in elements of 0.05 m (as cavity-bem.toml), MSH 4.1 ASCII and binary.
"""

import math

import gmsh


def cavity(path, binary):
    gmsh.initialize()
    gmsh.option.setNumber("General.Terminal", 0)
    gmsh.model.add("cavity")
    n = round(2 * math.pi / 0.05)
    c = gmsh.model.geo.addPoint(0, 0, 0)
    p = [gmsh.model.geo.addPoint(math.cos(a), math.sin(a), 0) for a in (0, 2 * math.pi / 3, 4 * math.pi / 3)]
    arcs = [gmsh.model.geo.addCircleArc(p[k], c, p[(k + 1) % 3]) for k in range(3)]
    for a in arcs:
        gmsh.model.geo.mesh.setTransfiniteCurve(a, n // 3 + 1)
    gmsh.model.geo.synchronize()
    gmsh.model.addPhysicalGroup(1, arcs, name="inner")
    gmsh.model.mesh.generate(1)
    gmsh.option.setNumber("Mesh.MshFileVersion", 4.1)
    gmsh.option.setNumber("Mesh.Binary", 1 if binary else 0)
    gmsh.write(path)
    gmsh.finalize()


if __name__ == "__main__":
    cavity("cavity-r1.msh", False)
    cavity("cavity-r1-binary.msh", True)
