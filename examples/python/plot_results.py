#!/usr/bin/env python3
"""Publication figures from a bemdem results.h5: probe histories and particle frames.

    pip install h5py matplotlib numpy
    python3 examples/python/plot_results.py out/demo-cavity/results.h5 --out figures
    python3 examples/python/plot_results.py out/demo-fracture/results.h5 --frames 8,27 \
        --field speed --format pdf

Writes FIGURES/probes.FORMAT (every probe, the analytic solution dashed where the run has one)
and, for each requested frame, FIGURES/frame-NNNNN-FIELD.FORMAT (disks to scale, one colour
scale for all requested frames). The layout of results.h5 (DESIGN §7):

    /time                     (n,)     s
    /probes/NAME              (n,)     m      e.g. A.ur, tip.ux
    /analytic/NAME            (n,)     m      only where the case has an analytic solution
    /radius                   (p,)     m
    /frames/time, step        (f,)     s, 1
    /frames/position          (f, p, 2) m     also displacement, velocity [m/s], force [N]
    /frames/rotation          (f, p)   rad    also angular_velocity [rad/s]
    /frames/damage            (f, p)   broken fraction of the initial bonds
    /frames/stress            (f, p, 4) Pa    Love-Weber: sxx, sxy, syx, syy
    /broken_bonds/...         (b,)     time, step, i, j, mode, x, y, normal_force, shear_force
    /probe_stress/NAME        (f, 4)   Pa     mean stress of a particle probe's particles
    attributes case_toml (the resolved case), version; every dataset has the
    attributes unit and description
"""
import argparse
import pathlib
import sys


def parse_args(argv):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("results", type=pathlib.Path, help="results.h5 written by dem-runner")
    ap.add_argument("--out", type=pathlib.Path, help="output directory (default: beside results.h5, figures/)")
    ap.add_argument("--format", default="png", choices=["png", "pdf", "svg"])
    ap.add_argument("--probes", help="comma-separated probe names (default: all)")
    ap.add_argument("--frames", default="", help="comma-separated frame indices, or 'all' (default: none)")
    ap.add_argument("--field", default="speed", choices=["speed", "damage", "displacement"],
                    help="what colours the particles")
    ap.add_argument("--dpi", type=int, default=200)
    return ap.parse_args(argv)


def fail(msg):
    sys.exit(f"plot_results.py: {msg}")


def probe_figure(f, names, path, dpi):
    import matplotlib.pyplot as plt

    t = f["time"][()]
    fig, ax = plt.subplots(figsize=(6.4, 3.8), constrained_layout=True)
    for k, name in enumerate(names):
        colour = f"C{k % 10}"
        ax.plot(t, f["probes"][name][()], color=colour, lw=1.4, label=name)
        if "analytic" in f and name in f["analytic"]:
            ax.plot(t, f["analytic"][name][()], color="k", lw=1.0, ls="--", zorder=3,
                    label=f"{name} analytic")
    ax.set_xlabel("t [s]")
    ax.set_ylabel("u [m]")
    ax.ticklabel_format(axis="both", style="sci", scilimits=(-2, 4), useMathText=True)
    ax.set_xlim(t[0], t[-1])
    ax.grid(True, lw=0.4, alpha=0.5)
    ax.legend(loc="center left", bbox_to_anchor=(1.02, 0.5), frameon=False, fontsize="small")
    fig.savefig(path, dpi=dpi)
    plt.close(fig)


def field_of(frames, k, field):
    import numpy as np

    if field == "speed":
        return np.linalg.norm(frames["velocity"][k], axis=1), "speed [m/s]", "viridis"
    if field == "displacement":
        return np.linalg.norm(frames["displacement"][k], axis=1), "|u| [m]", "viridis"
    return frames["damage"][k], "damage (broken bond fraction)", "magma_r"


def frame_figures(f, keys, field, out, fmt, dpi):
    import matplotlib.pyplot as plt
    import numpy as np
    from matplotlib.collections import PatchCollection
    from matplotlib.patches import Circle

    radius = f["radius"][()]
    frames = f["frames"]
    values = [field_of(frames, k, field)[0] for k in keys]
    # One colour scale for all frames, so that they compare.
    vmax = max(float(np.nanmax(v)) for v in values) if field != "damage" else 1.0
    vmax = vmax if vmax > 0 else 1.0
    written = []
    for k, v in zip(keys, values):
        x = frames["position"][k]
        _, label, cmap = field_of(frames, k, field)
        fig, ax = plt.subplots(figsize=(5.2, 4.6), constrained_layout=True)
        disks = PatchCollection([Circle(c, r) for c, r in zip(x, radius)], cmap=cmap, linewidths=0)
        disks.set_array(v)
        disks.set_clim(0.0, vmax)
        ax.add_collection(disks)
        ax.set_aspect("equal")
        ax.autoscale_view()
        ax.set_xlabel("x [m]")
        ax.set_ylabel("y [m]")
        ax.set_title(f"t = {frames['time'][k] * 1e3:.0f} ms")
        fig.colorbar(disks, ax=ax, label=label)
        path = out / f"frame-{int(k):05d}-{field}.{fmt}"
        fig.savefig(path, dpi=dpi)
        plt.close(fig)
        written.append(path)
    return written


def main(argv=None):
    args = parse_args(argv)
    try:
        import h5py
        import matplotlib

        matplotlib.use("Agg")
    except ImportError as e:
        fail(f"needs h5py and matplotlib ({e}); pip install h5py matplotlib numpy")
    if not args.results.is_file():
        fail(f"{args.results}: no such file")
    out = args.out or args.results.parent / "figures"
    out.mkdir(parents=True, exist_ok=True)
    try:
        f = h5py.File(args.results, "r")
    except OSError as e:
        fail(f"{args.results}: not an HDF5 file ({e})")
    with f:
        for key in ("time", "probes", "radius", "frames"):
            if key not in f:
                fail(f"{args.results}: no /{key}; is this a dem-runner results.h5?")
        names = list(f["probes"].keys())
        if args.probes:
            asked = [p.strip() for p in args.probes.split(",") if p.strip()]
            missing = [p for p in asked if p not in names]
            if missing:
                fail(f"{args.results}: no probe {', '.join(missing)} (has: {', '.join(names)})")
            names = asked
        written = []
        if names:
            path = out / f"probes.{args.format}"
            probe_figure(f, names, path, args.dpi)
            written.append(path)
        keys = list(range(len(f["frames"]["time"]))) if "time" in f["frames"] else []
        if args.frames == "all":
            chosen = keys
        elif args.frames:
            try:
                chosen = [keys[int(i)] for i in args.frames.split(",")]
            except (ValueError, IndexError):
                fail(f"--frames {args.frames}: frame indices are 0..{len(keys) - 1}")
        else:
            chosen = []
        written += frame_figures(f, chosen, args.field, out, args.format, args.dpi) if chosen else []
    for p in written:
        print(p)


if __name__ == "__main__":
    main()
