#!/usr/bin/env python3
"""Overhead of a Python-driven run against the binary on the same case (issue 17).

Interleaves, REPEATS times: `dem-runner run CASE --out DIR` (a process: start, read, run, write
the outputs) and `bemdem.run(CASE, out=DIR)` (the same work in this process), plus
`bemdem.run(CASE)` (no files: what a study in Python does), and prints the medians and ratios.

    python examples/python/bench_overhead.py data/cases/rod-dem.toml
    python examples/python/bench_overhead.py data/cases/cavity-coupled-20cm.toml --operators OPS.h5
"""

import argparse
import pathlib
import statistics
import subprocess
import tempfile
import time

import bemdem

ROOT = pathlib.Path(__file__).resolve().parents[2]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("case")
    ap.add_argument("--operators")
    ap.add_argument("--repeats", type=int, default=11)
    ap.add_argument("--binary", default=str(ROOT / "target" / "release" / "dem-runner"))
    args = ap.parse_args()
    extra = ["--operators", args.operators] if args.operators else []
    case = bemdem.Case.load(args.case)
    times = {"binary": [], "python, out=": [], "python, in memory": []}
    with tempfile.TemporaryDirectory() as tmp:
        out = pathlib.Path(tmp)
        for k in range(args.repeats):
            t0 = time.perf_counter()
            subprocess.run([args.binary, "run", args.case, "--out", str(out / f"b{k}"), *extra], check=True, capture_output=True)
            times["binary"].append(time.perf_counter() - t0)
            t0 = time.perf_counter()
            bemdem.run(bemdem.Case.load(args.case), args.operators, out=out / f"p{k}")
            times["python, out="].append(time.perf_counter() - t0)
            t0 = time.perf_counter()
            bemdem.run(case, args.operators)
            times["python, in memory"].append(time.perf_counter() - t0)
    base = statistics.median(times["binary"])
    print(f"{case.name}: median of {args.repeats} interleaved runs")
    for name, ts in times.items():
        m = statistics.median(ts)
        print(f"  {name:18s} {m * 1e3:9.1f} ms  ({m / base:.3f} x binary)")


if __name__ == "__main__":
    main()
