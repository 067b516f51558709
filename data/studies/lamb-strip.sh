#!/bin/sh
# Issue 14, the free surface (docs/free-surface.md): Lamb's problem for a strip by the BEM
# half-plane against the Laplace/Fourier reference (data/studies/lamb-strip.py, committed as
# data/studies/results/lamb-strip-reference.csv). Builds data/cases/lamb-strip-bem.toml
# (|x| < 20 m, elements 0.25 m, Δt = 5 ms, 0-2.4 s), runs it and prints, per probe on the
# surface (x = 5, 10 m) and component, the RMS and max difference as % of the component's
# largest value over the run, and the reference's own error (its series against 2/3 of its
# terms) beside.
# About 30 s and 0.4 GB (the operator file) on 2 cores. Run from the repository root after `cargo build --release`.
# SET="--set key=value ..." changes the case (e.g. SET="--set geometry.element_length=0.125").
# REFERENCE=... compares with another output of lamb-strip.py.
set -eu
case=data/cases/lamb-strip-bem.toml
bin=target/release
out=${OUT:-out/lamb-strip}
ref=${REFERENCE:-data/studies/results/lamb-strip-reference.csv}
mkdir -p "$out"
# shellcheck disable=SC2086 # SET is a list of options
$bin/bem-assembler build "$case" -o "$out/ops.h5" --force --no-g-h ${SET:-} 2>&1 | grep -E "assembled|free surface"
# shellcheck disable=SC2086
$bin/dem-runner run "$case" --operators "$out/ops.h5" --out "$out/run" ${SET:-} 2>&1 | grep -E "steps in|come back" || true
python3 - "$out/run/probes.csv" "$ref" <<'EOF'
import csv, math, sys
def table(path):
    with open(path) as f:
        rows = list(csv.reader(f))
    return {name: [float(r[k]) for r in rows[1:]] for k, name in enumerate(rows[0])}
bem, ref = table(sys.argv[1]), table(sys.argv[2])
# The reference's times, read off the BEM's (z down there, y up here).
at = {round(t, 9): n for n, t in enumerate(bem["t"])}
for x in ("5", "10"):
    for comp, col, sign in (("u_z", "uy", -1.0), ("u_x", "ux", 1.0)):
        pairs = [(sign * bem[f"x{x}.{col}"][at[round(t, 9)]], r, e)
                 for t, r, e in zip(ref["t"], ref[f"u{comp[-1]}_{x}"], ref[f"u{comp[-1]}_{x}_error"])
                 if round(t, 9) in at]
        scale = max(abs(r) for _, r, _ in pairs)
        d = [abs(b - r) / scale for b, r, _ in pairs]
        own = max(e for _, _, e in pairs) / scale
        print(f"x = {x} m {comp}: {len(d)} times, RMS {100 * math.sqrt(sum(v * v for v in d) / len(d)):.3f} %, "
              f"max {100 * max(d):.3f} % of {scale:.4e} m; the reference's own error: max {100 * own:.3f} %")
EOF
