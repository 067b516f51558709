#!/usr/bin/env python3
"""The Gmsh meshes of the cases in data/cases (issue 14): run with the `gmsh` Python package
(pip install gmsh) from this folder. Each boundary is a closed loop of curves with a Physical
Curve name: the names are the case's boundary names (`load.boundary`), and a loop named
"interface" is the outer boundary of a coupled case's DEM region.

  cavity-r1.msh, cavity-r1-binary.msh: the paper's cavity, a circle of radius 1 m named "inner",
      in elements of 0.05 m (as cavity-bem.toml), MSH 4.1 ASCII and binary.
  tunnel-horseshoe.msh: a horseshoe tunnel 2 m wide (floor y = 0 named "floor", walls and a
      semicircular roof of radius 1 m about (0, 1) named "wall") inside a circle of radius 3.5 m
      about (0, 1) named "interface" (the DEM region's outer boundary), elements of 0.2 m.
  lamb-strip.msh: a free surface (an open chain of curves, docs/free-surface.md), the line
      y = 0 over |x| < 10 m: the strip |x| < 0.5 m named "strip", the rest "ground", elements
      of 0.25 m (as lamb-strip-bem.toml with surface |x| < 10 m).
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


def tunnel(path):
    gmsh.initialize()
    gmsh.option.setNumber("General.Terminal", 0)
    gmsh.model.add("tunnel")
    geo = gmsh.model.geo
    pt = lambda x, y: geo.addPoint(x, y, 0, 0.2)
    a, b, c, d, o = pt(-1, 0), pt(1, 0), pt(1, 1), pt(-1, 1), pt(0, 1)
    top = pt(0, 2)
    floor = geo.addLine(a, b)
    wall = [geo.addLine(b, c), geo.addCircleArc(c, o, top), geo.addCircleArc(top, o, d), geo.addLine(d, a)]
    ring = [pt(3.5 * math.cos(t), 1 + 3.5 * math.sin(t)) for t in (0, 2 * math.pi / 3, 4 * math.pi / 3)]
    outer = [geo.addCircleArc(ring[k], o, ring[(k + 1) % 3]) for k in range(3)]
    geo.synchronize()
    gmsh.model.addPhysicalGroup(1, [floor], name="floor")
    gmsh.model.addPhysicalGroup(1, wall, name="wall")
    gmsh.model.addPhysicalGroup(1, outer, name="interface")
    gmsh.option.setNumber("Mesh.MeshSizeMax", 0.2)
    gmsh.model.mesh.generate(1)
    gmsh.option.setNumber("Mesh.MshFileVersion", 4.1)
    gmsh.option.setNumber("Mesh.Binary", 0)
    gmsh.write(path)
    gmsh.finalize()


def lamb_strip(path):
    gmsh.initialize()
    gmsh.option.setNumber("General.Terminal", 0)
    gmsh.model.add("lamb-strip")
    geo = gmsh.model.geo
    p = [geo.addPoint(x, 0, 0) for x in (-10.0, -0.5, 0.5, 10.0)]
    lines = [geo.addLine(p[k], p[k + 1]) for k in range(3)]
    for line, elements in zip(lines, (38, 4, 38)):
        geo.mesh.setTransfiniteCurve(line, elements + 1)
    geo.synchronize()
    gmsh.model.addPhysicalGroup(1, [lines[0], lines[2]], name="ground")
    gmsh.model.addPhysicalGroup(1, [lines[1]], name="strip")
    gmsh.model.mesh.generate(1)
    gmsh.option.setNumber("Mesh.MshFileVersion", 4.1)
    gmsh.option.setNumber("Mesh.Binary", 0)
    gmsh.write(path)
    gmsh.finalize()


if __name__ == "__main__":
    cavity("cavity-r1.msh", False)
    cavity("cavity-r1-binary.msh", True)
    tunnel("tunnel-horseshoe.msh")
    lamb_strip("lamb-strip.msh")
