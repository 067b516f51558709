#!/bin/bash
# Issue 13: a coupled case's errors over CQ schemes and BEM steps (bem.dt), with the operator
# file's build time and size and the run time, so that users can choose.
# usage: data/studies/bem-step.sh [CASE] [SCHEME:DT_B ...]
#   default: cavity-coupled-10cm.toml at bdf2:1e-3 bdf2:4e-3 radau2:3e-3 radau2:4e-3 radau2:6e-3
# Binaries: target/release. One row per (scheme, Δt_B): every probe's RMS / max error.
set -eu
cd "$(dirname "$0")/../.."
CASE=${1:-data/cases/cavity-coupled-10cm.toml}; shift || true
CONFIGS=${*:-bdf2:1e-3 bdf2:4e-3 radau2:3e-3 radau2:4e-3 radau2:6e-3}
W=$(mktemp -d); trap 'rm -rf "$W"' EXIT
B=target/release
printf "%-7s %-8s %-4s %-7s %-9s %-8s %s\n" scheme dt_B k beta build_s MiB "run_s  errors (RMS / max of the static displacement)"
for c in $CONFIGS; do
  m=${c%%:*}; dt=${c##*:}
  t0=$(date +%s.%N)
  if ! $B/bem-assembler build "$CASE" --no-g-h --set bem.cq=$m --set bem.dt=$dt -o "$W/ops.h5" >/dev/null 2>"$W/b.log"; then
    printf "%-7s %-8s %s\n" $m $dt "build failed: $(tail -1 "$W/b.log")"; continue
  fi
  t1=$(date +%s.%N)
  $B/dem-runner run "$CASE" --set bem.cq=$m --set bem.dt=$dt --operators "$W/ops.h5" --out "$W/out" >/dev/null 2>"$W/r.log" || true
  t2=$(date +%s.%N)
  step=$(grep -E "^BEM step" "$W/r.log" || true)
  k=$(echo "$step" | sed -n 's/.*= \([0-9]*\) DEM steps.*/\1/p'); beta=$(echo "$step" | sed -n 's/.*element = \([0-9.]*\).*/\1/p')
  errs=$(grep -E "RMS" "$W/r.log" | sed 's/ of the static displacement//; s/RMS //; s/, max / \/ /' | tr '\n' ';')
  [ -n "$errs" ] || errs="run failed: $(tail -1 "$W/r.log")"
  printf "%-7s %-8s %-4s %-7s %-9.2f %-8s %-6.2f %s\n" $m $dt "$k" "$beta" "$(echo "$t1 - $t0" | bc)" "$(du -m "$W/ops.h5" | cut -f1)" \
    "$(echo "$t2 - $t1" | bc)" "$errs"
done
