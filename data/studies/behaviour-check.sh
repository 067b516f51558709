#!/bin/bash
# Behaviour check for refactors: runs every case in data/cases for 150 steps, the 35 cm cavity
# on the paper path, and builds two operator files, with the binaries in BINDIR, into OUTDIR.
# Run it with the binaries of the old and the new main, then compare:
#   for d in OLD/*/; do cmp $d/probes.csv NEW/$(basename $d)/probes.csv; done; cmp OLD/*.h5 NEW/...
# usage: data/studies/behaviour-check.sh BINDIR OUTDIR   (about 40 s on 2 cores)
set -u
B=$1; O=$2; mkdir -p "$O"
cd "$(dirname "$0")/../.."
for f in data/cases/*.toml; do
  n=$(basename "$f" .toml)
  dt=$(grep -E '^\s*dt\s*=' "$f" | head -1 | sed 's/.*=\s*//; s/\s*#.*//')
  dur=$(python3 -c "print(150*$dt)")
  "$B/dem-runner" run "$f" --out "$O/$n" --set time.duration="$dur" > "$O/$n.log" 2>&1 || echo "FAIL $n"
done
"$B/dem-runner" run data/cases/cavity-coupled-35cm.toml --out "$O/paper35" --coupling paper \
  --set time.duration=0.15 > "$O/paper35.log" 2>&1 || echo "FAIL paper"
"$B/bem-assembler" build data/cases/cavity-bem.toml -o "$O/cavity-bem.h5" --set time.duration=0.15 \
  > "$O/b1.log" 2>&1 || echo "FAIL cavity-bem build"
"$B/bem-assembler" build data/cases/rod-coupled-regular-12.5cm.toml -o "$O/rod125.h5" \
  --set time.duration=3e-4 > "$O/b2.log" 2>&1 || echo "FAIL rod build"
"$B/dem-runner" run data/cases/rod-coupled-regular-12.5cm.toml --operators "$O/rod125.h5" \
  --out "$O/rod125-mapped" --set time.duration=3e-4 > "$O/rod125m.log" 2>&1 || echo "FAIL mapped run"
