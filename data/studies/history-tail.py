#!/usr/bin/env python3
"""Issue 15: how compressible is the tail of a coupled case's CQ history?

Measures, on an operator file and the run that used it, what a fast history has to reach:
  - the cancellation in f_B = S^(0) u^(n) + sum_k S^(k) u^(n-k) (max |f_B| against the
    largest term), which sets how exactly the history must be summed;
  - the force error of cutting the history after K lags;
  - the force error of a near window of n0 direct lags plus a tail of R geometric sequences
    lambda_r^k B_r (poles by ESPRIT on a random sketch of the lags' temporal subspace, B_r by
    least squares over every stored lag).

usage (target/pyenv has h5py and numpy):
  bem-assembler build data/cases/cavity-coupled-20cm.toml --set time.duration=2.4 --no-g-h -o ops.h5
  dem-runner run data/cases/cavity-coupled-20cm.toml --operators ops.h5 --set time.duration=2.4 \\
      --set output.frames=2400 --out run     # one frame per step: the interface history
  target/pyenv/bin/python data/studies/history-tail.py ops.h5 run/results.h5 [n0 [R ...]]
"""

import sys

import h5py
import numpy as np


def history(w, u, lags):
    """h[n] = sum over lags k <= n of w[k] u[n - k]."""
    h = np.zeros_like(u)
    for k in lags:
        h[k:] += u[: len(u) - k] @ w[k].T
    return h


def main(ops_path, results_path, n0=64, poles=(20, 80, 160)):
    ops = h5py.File(ops_path, "r")
    s = ops["/cq/S"][...]
    steps = s.shape[0] - 1
    frames = h5py.File(results_path, "r")["frames/displacement"][...]
    if frames.shape[0] < steps + 1:
        sys.exit(f"{results_path}: {frames.shape[0]} frames; the run needs one per step ({steps + 1})")
    u = frames[: steps + 1, ops["coupling/particles"][...], :].reshape(steps + 1, -1)
    full = history(s, u, range(1, steps + 1))
    local = u @ s[0].T
    scale = np.abs(local + full).max()
    print(f"max |f_B| {scale:.4g}, max |S^(0) u| {np.abs(local).max():.4g}: cancellation x{np.abs(local).max() / scale:.0f}")
    for cut in (steps // 8, steps // 4, steps // 2):
        print(f"history cut after {cut} lags: force error {np.abs(history(s, u, range(cut + 1, steps + 1))).max() / scale:.2e} of max |f_B|")
    tail = s[n0 + 1 :].reshape(steps - n0, -1)
    k = np.arange(tail.shape[0])
    left, sv, _ = np.linalg.svd(tail, full_matrices=False)
    rank = int((sv > 1e-12 * sv[0]).sum())
    sketch = (left[:, :rank] * sv[:rank]) @ np.random.default_rng(0).standard_normal((rank, 8))
    rows = tail.shape[0] // 2
    hankel = np.concatenate(
        [np.lib.stride_tricks.sliding_window_view(sketch[:, c], rows).T for c in range(sketch.shape[1])], axis=1
    )
    q, hsv, _ = np.linalg.svd(hankel, full_matrices=False)
    print(f"lags > {n0}: temporal rank {rank}; Hankel singular values 1e-4, 1e-6 at {np.searchsorted(-hsv / hsv[0], -1e-4)}, {np.searchsorted(-hsv / hsv[0], -1e-6)}")
    exact = history(s, u, range(n0 + 1, steps + 1))
    for r in poles:
        qr = q[:, :r]
        lam = np.linalg.eigvals(np.linalg.lstsq(qr[:-1], qr[1:], rcond=None)[0])
        v = lam[None, :] ** k[:, None]
        b = np.linalg.lstsq(v, tail.astype(complex), rcond=None)[0]
        fit = np.concatenate([np.zeros((n0 + 1, tail.shape[1])), (v @ b).real]).reshape(s.shape)
        err_w = np.abs(fit[n0 + 1 :] - s[n0 + 1 :]).max() / np.abs(s[n0 + 1 :]).max()
        err_f = np.abs(history(fit, u, range(n0 + 1, steps + 1)) - exact).max() / scale
        print(f"n0 {n0} + {r} poles: weight error {err_w:.2e} of the tail's max, force error {err_f:.2e} of max |f_B|")


if __name__ == "__main__":
    if len(sys.argv) < 3:
        sys.exit(__doc__)
    a = sys.argv[1:]
    main(a[0], a[1], *([int(a[2])] if len(a) > 2 else []), *([tuple(int(x) for x in a[3:])] if len(a) > 3 else []))
