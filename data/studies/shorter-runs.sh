#!/bin/bash
# Issue 19: runs shorter than their operator file. Builds the operators of a coupled case for
# its full duration and for shorter ones, runs each shorter case against both files, and
# prints the largest probe difference relative to the largest probe value.
# usage: data/studies/shorter-runs.sh [CASE] [DURATIONS...]   (default: the 10 cm cavity, 0.3 0.45)
# Binaries: target/release (cargo build --release first). About a minute for the default.
set -eu
cd "$(dirname "$0")/../.."
CASE=${1:-data/cases/cavity-coupled-10cm.toml}; shift || true
DURS=${*:-0.3 0.45}
W=$(mktemp -d); trap 'rm -rf "$W"' EXIT
B=target/release
$B/bem-assembler build "$CASE" --no-g-h -o "$W/full.h5" >/dev/null 2>"$W/full.log"
echo "case $CASE: full file $(du -m "$W/full.h5" | cut -f1) MiB"
for d in $DURS; do
  $B/bem-assembler build "$CASE" --no-g-h -o "$W/own-$d.h5" --set time.duration=$d >/dev/null 2>"$W/own.log"
  $B/dem-runner run "$CASE" --set time.duration=$d --operators "$W/full.h5" --out "$W/on-full-$d" >/dev/null 2>&1
  $B/dem-runner run "$CASE" --set time.duration=$d --operators "$W/own-$d.h5" --out "$W/on-own-$d" >/dev/null 2>&1
  python3 - "$W/on-full-$d/probes.csv" "$W/on-own-$d/probes.csv" "$d" <<'PY'
import sys
rows = [[list(map(float, l.split(",")[1:])) for l in open(p).read().splitlines()[1:]] for p in sys.argv[1:3]]
scale = max(abs(v) for r in rows[1] for v in r)
worst = max(abs(a - b) for ra, rb in zip(*rows) for a, b in zip(ra, rb))
print(f"  duration {sys.argv[3]} s: max |difference| = {worst / scale:.2e} of the largest probe value")
PY
done
