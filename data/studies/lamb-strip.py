#!/usr/bin/env python3
"""Issue 14: the reference for the free surface, Lamb's problem for a strip, independent of the BEM.

A pressure p0 H(t) on the strip |x| < a of the surface z = 0 of an elastic half-plane z > 0
(z down, plane strain). The surface displacements at distances x from the strip's centre, from
the Laplace (s) / Fourier (xi) domain solution (Graff, Wave Motion in Elastic Solids, §6.1;
Achenbach, Wave Propagation in Elastic Solids, §7.2):

  u_z(x, s) = (1/pi) int_0^inf  alpha k_s^2 / (mu R)          p(xi, s) cos(xi x) dxi,
  u_x(x, s) = (1/pi) int_0^inf  xi (2 xi^2 + k_s^2 - 2 alpha beta) / (mu R) p(xi, s) sin(xi x) dxi,

  alpha = sqrt(xi^2 + s^2 / c_p^2), beta = sqrt(xi^2 + s^2 / c_s^2), k_s = s / c_s,
  R = (2 xi^2 + k_s^2)^2 - 4 xi^2 alpha beta (Rayleigh's function), p(xi, s) = 2 p0 sin(xi a) / (xi s).

The xi integrals are done by QUADPACK's oscillatory rules (QAWO on pieces cut at the branch
points xi = |Im s| / c and the Rayleigh pole, where they come close to the real axis for
s = sigma + i omega; QAWF on the tail). The time histories come from the Fourier-series
(Durbin) inversion on s_k = sigma + i k pi / T, accelerated by Wynn's epsilon algorithm.

Checks this script asserts (printed with their figures):
  - under the centre, before the strip's edges are heard (t < a / c_p): the 1D plane wave
    u_z = p0 t / (rho c_p);
  - nothing before the P wave arrives, t < (x - a) / c_p;
and prints, per column, the difference between the series of `terms` and of 2/3 of them: the
inversion's own error, largest at the kinks where the waves arrive, written beside the values.

usage: python data/studies/lamb-strip.py OUT.csv [terms]      (numpy, scipy; about 15 min on 2 cores)
The CSV holds t and uz, ux (with their error columns) at x = 10 a and x = 20 a (5 and 10 strip
widths), z down.
"""

import sys
import warnings
from multiprocessing import Pool

import numpy as np
from scipy.integrate import IntegrationWarning, quad

# The material and strip of the comparison: the BEM free-surface case must use the same.
E, NU, RHO = 1.0e5, 0.25, 1000.0
MU = E / (2 * (1 + NU))
LAME = E * NU / ((1 + NU) * (1 - 2 * NU))
CP, CS = np.sqrt((LAME + 2 * MU) / RHO), np.sqrt(MU / RHO)
A, P0 = 0.5, 1.0e3
C_R = 0.9194 * CS  # Rayleigh speed at nu = 1/4 (root of the Rayleigh equation)


def _oscillatory(fun, w, kind, marks, top):
    """int_0^inf fun(xi) trig(w xi) dxi for complex fun, trig = sin or cos."""
    sign = -1.0 if (w < 0 and kind == "sin") else 1.0
    w = abs(w)
    if w == 0.0 and kind == "sin":
        return 0.0
    cuts = {0.0, top}
    for m in marks:
        cuts |= {c for c in (0.98 * m, m, 1.02 * m) if 0 < c < top}
    cuts = sorted(cuts)
    total = 0.0
    opts = dict(weight=kind, wvar=w, epsabs=1e-30, epsrel=1e-11)
    for part in (np.real, np.imag):
        g = lambda xi: part(fun(xi))
        piece = sum(quad(g, lo, hi, limit=500, **opts)[0] for lo, hi in zip(cuts, cuts[1:]))
        piece += quad(g, top, np.inf, limlst=200, **opts)[0]
        total = total + (piece if part is np.real else 1j * piece)
    return sign * total


def transformed(x, s):
    """(u_z, u_x)(x, s): the Laplace transforms of the surface displacements at x."""
    ks2 = s * s / CS**2

    def kernels(xi):
        al, be = np.sqrt(xi * xi + s * s / CP**2), np.sqrt(xi * xi + ks2)
        q = 2 * xi * xi + ks2
        r = q * q - 4 * xi * xi * al * be
        return al * ks2 / (MU * r), (q - 2 * al * be) / (MU * r)

    marks = sorted({abs(s.imag) / c for c in (CP, CS, C_R)})
    top = 2.0 * max(marks) + 20.0 / A
    fz = lambda xi: kernels(max(xi, 1e-12))[0] / max(xi, 1e-12)
    fx = lambda xi: kernels(xi)[1]
    # sin(xi a) cos(xi x) and sin(xi a) sin(xi x) as sums of single trigonometric factors.
    uz = (_oscillatory(fz, A + x, "sin", marks, top) + _oscillatory(fz, A - x, "sin", marks, top)) * P0 / np.pi / s
    ux = (_oscillatory(fx, A - x, "cos", marks, top) - _oscillatory(fx, A + x, "cos", marks, top)) * P0 / np.pi / s
    return uz, ux


def _job(args):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", IntegrationWarning)
        return transformed(*args)


def wynn(partial):
    """Wynn's epsilon algorithm on the last partial sums (rows: terms, columns: times)."""
    e_prev, e = np.zeros_like(partial[1:]), partial.copy()
    best = e[-1]
    for k in range(1, len(partial)):
        with np.errstate(divide="ignore", invalid="ignore"):
            diff = e[1:] - e[:-1]
            e_next = e_prev[: len(diff)] + 1.0 / diff
        e_prev, e = e[1:], e_next
        if k % 2 == 0 and len(e):
            best = np.where(np.isfinite(e[-1]), e[-1], best)
    return best


def invert(values, sigma, half_period, times, window=24):
    """Durbin: f(t) = e^(sigma t) / T [F_0 / 2 + sum_k Re F_k e^(i k pi t / T)], 0 < t < 2T."""
    k = np.arange(len(values))
    terms = np.real(np.asarray(values)[:, None] * np.exp(1j * np.outer(k, np.pi * times / half_period)))
    terms[0] *= 0.5
    partial = np.cumsum(terms, axis=0)[-window:]
    return np.exp(sigma * times) / half_period * wynn(partial)


def histories(xs, times, terms, half_period, pool, fewer=None):
    """u_z, u_x at each x over `times`, with `terms` series terms; with `fewer`, also from
    the first `fewer` of the same terms (the series' own error), as ((u_z, u_x), (u_z, u_x))."""
    sigma = np.log(1e8) / (2 * half_period)  # aliasing from t + 2T about 1e-8 relative
    s = sigma + 1j * np.pi * np.arange(terms) / half_period
    s[0] = sigma
    out = {}
    for x in xs:
        f = pool.map(_job, [(x, sk) for sk in s])
        both = tuple(invert([v[c] for v in f], sigma, half_period, times) for c in (0, 1))
        if fewer:
            both = (both, tuple(invert([v[c] for v in f[:fewer]], sigma, half_period, times) for c in (0, 1)))
        out[x] = both
    return out


def main(path, terms=1200):
    with Pool(2) as pool:
        # Check 1: the plane wave under the centre before the edges are heard.
        t_c = np.linspace(0.005, 0.9 * A / CP, 6)
        centre = histories([0.0], t_c, 400, 0.25, pool)[0.0][0]
        plane = P0 * t_c / (RHO * CP)
        err_c = np.abs(centre - plane).max() / plane.max()
        print(f"centre, t < a/c_p: u_z against p0 t/(rho c_p): {err_c:.2e} of the largest")
        assert err_c < 1e-3, err_c
        xs = (20 * A, 10 * A)
        t = np.linspace(0.0, 2.4, 481)[1:]
        fewer = terms * 2 // 3
        both = histories(xs, t, terms, 4.0, pool, fewer)
    cols, header = [t], ["t"]
    for x in xs:
        arrival = (x - A) / CP
        for c, name in ((0, "uz"), (1, "ux")):
            u, v = both[x][0][c], both[x][1][c]
            scale = np.abs(u).max()
            early = np.abs(u[t < 0.95 * arrival]).max() / scale
            diff = np.abs(u - v) / scale
            print(
                f"x = {x:g} m {name}: max {scale:.4e}; before the P arrival {early:.1e}; "
                f"{terms} against {fewer} terms: max {diff.max():.1e} (at t = {t[diff.argmax()]:.3f} s), RMS {np.sqrt((diff**2).mean()):.1e}"
            )
            assert early < 1e-3, early
            # The series' own error, largest at the arrivals' kinks: a column beside the values.
            cols += [u, np.abs(u - v)]
            header += [f"{name}_{x:g}", f"{name}_{x:g}_error"]
    np.savetxt(path, np.column_stack(cols), delimiter=",", header=",".join(header), comments="", fmt="%.9e")
    print(f"wrote {path}")


if __name__ == "__main__":
    if len(sys.argv) < 2:
        sys.exit(__doc__)
    main(sys.argv[1], *(int(a) for a in sys.argv[2:3]))
