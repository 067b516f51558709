#!/usr/bin/env python3
"""Calibrate micro parameters of a bemdem case with GrainLearning's iterative Bayesian filter,
driving bemdem.run in-process (as the paper calibrated f_e with GrainLearning, §4.1-4.2).

The observations are the case's own analytic solution at one probe (DESIGN §10), sampled every
--every steps; each GrainLearning sample is one run of the case with its parameter values. The
posterior at the last time step multiplies the likelihoods of every sampled time, so its mean
moves to the values that minimise the squared error over the whole history: the objective of
`dem-runner calibrate` (RMS error), reached by sampling instead of a line search.

Two choices make GrainLearning work on these histories (both in `calibration()` below):
- the covariance is scaled with the largest observation (``scale_cov_with_max``), not with each
  observation: a displacement that is 0 at t = 0 would otherwise make it singular;
- the data go to GrainLearning as arrays in memory (``system.set_sim_data``), not through
  probes.csv: no file format to convert.

    python examples/python/calibrate_grainlearning.py data/cases/rod-dem.toml --probe tip \\
        --param contact.f_e=60:100
    python examples/python/calibrate_grainlearning.py data/cases/cavity-coupled-20cm.toml \\
        --probe A --param contact.f_e=5:20 --samples 16 --iterations 6

Needs `pip install grainlearning` and the bemdem package (`pip install ./python`).
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time

import numpy as np

import bemdem


def parse_param(text: str):
    """KEY=LO:HI -> (key, lo, hi)."""
    try:
        key, rng = text.split("=", 1)
        lo, hi = (float(x) for x in rng.split(":"))
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not KEY=LO:HI, e.g. contact.f_e=60:100") from None
    if not lo < hi:
        raise argparse.ArgumentTypeError(f"{text!r}: needs LO < HI")
    return key, lo, hi


def observations(result: bemdem.Result, probe: str, every: int):
    """The probe's columns and the sampled time indices (t = 0 excluded: nothing has moved)."""
    columns = [c for c in result.columns if c == probe or c.startswith(probe + ".")]
    if not columns:
        raise SystemExit(f"no probe {probe!r}; the case has {sorted({c.split('.')[0] for c in result.columns})}")
    if result.analytic is None:
        raise SystemExit("the case has no analytic solution to calibrate against")
    steps = np.arange(every, len(result.t), every)
    return columns, steps


def calibration(case, operators, probe, params, samples, iterations, every, threads, seed, quiet=False):
    """Runs the Bayesian calibration; returns (mean, cv, best, runs, seconds) per parameter."""
    from grainlearning import BayesianCalibration

    reference = bemdem.run(case, operators, threads=threads)
    columns, steps = observations(reference, probe, every)
    obs = np.array([reference.analytic[c][steps] for c in columns])
    runs = [0]

    def simulate(calib):
        data = []
        for values in calib.system.param_data:
            r = bemdem.run(case, operators, threads=threads, set={k: float(v) for (k, _, _), v in zip(params, values)})
            data.append([r.probes[c][steps] for c in columns])
            runs[0] += 1
        calib.system.set_sim_data(data)

    calib = BayesianCalibration.from_dict(
        {
            "num_iter": iterations,
            "callback": simulate,
            "system": {
                "param_names": [k for k, _, _ in params],
                "param_min": [lo for _, lo, _ in params],
                "param_max": [hi for _, _, hi in params],
                "num_samples": samples,
                "obs_data": obs,
                "obs_names": columns,
                "ctrl_data": reference.t[steps],
                "sim_name": case.name,
            },
            "inference": {
                "Bayes_filter": {"ess_target": 0.3, "scale_cov_with_max": True},
                "sampling": {"max_num_components": 1, "random_state": seed, "slice_sampling": True},
            },
            "save_fig": -1,
        }
    )
    t0 = time.monotonic()
    if quiet:
        import contextlib
        import io

        with contextlib.redirect_stdout(io.StringIO()):
            calib.run()
    else:
        calib.run()
    seconds = time.monotonic() - t0
    mean = calib.system.estimated_params[-1]
    cv = calib.system.estimated_params_cv[-1]
    best = calib.system.param_data[int(np.argmax(calib.inference.posterior))]
    return mean, cv, best, runs[0], seconds


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("case", help="case file (TOML) with an analytic solution")
    ap.add_argument("--probe", required=True, help="probe whose columns are the observations (e.g. tip, A)")
    ap.add_argument("--param", action="append", type=parse_param, required=True, help="KEY=LO:HI (repeatable)")
    ap.add_argument("--set", action="append", default=[], help="case override KEY=VALUE (repeatable)")
    ap.add_argument("--operators", help="operator file of a coupled case (default: built into a temporary store)")
    ap.add_argument("--samples", type=int, default=12, help="samples per iteration (default 12)")
    ap.add_argument("--iterations", type=int, default=5, help="iterations of the filter (default 5)")
    ap.add_argument("--every", type=int, default=5, help="observe every n-th step (default 5)")
    ap.add_argument("--threads", type=int, default=None, help="threads of each run (default all cores)")
    ap.add_argument("--seed", type=int, default=1, help="random state of GrainLearning's resampling")
    args = ap.parse_args(argv)
    try:
        import grainlearning  # noqa: F401
    except ImportError:
        print("GrainLearning is not installed: pip install grainlearning", file=sys.stderr)
        return 2
    case = bemdem.Case.load(args.case, set=args.set)
    with tempfile.TemporaryDirectory() as store:
        ops = args.operators
        if ops is None and case.kind != "dem":
            print(f"building the operators of {case.name} ...", file=sys.stderr)
            ops = bemdem.build_operators(case, store=store)
        mean, cv, best, runs, seconds = calibration(
            case, ops, args.probe, args.param, args.samples, args.iterations, args.every, args.threads, args.seed
        )
    print(f"{runs} runs in {seconds:.1f} s")
    for (key, _, _), m, c, b in zip(args.param, mean, cv, best):
        print(f"{key}: posterior mean {m:.6g}, spread (CV) {100 * c:.3g} %, most probable sample {b:.6g}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
