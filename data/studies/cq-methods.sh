#!/bin/bash
# Issue 13: the error table of a BEM-only case over CQ schemes and time steps, with assembly
# time, store size and run time, so that users can choose.
# usage: data/studies/cq-methods.sh [CASE] [DT...]   (default rod-bem.toml at 2.5e-6 ... 2e-5 s)
#        SET="--set key=value ..." changes the case, e.g. SET="--set geometry.element_length=0.03125";
#        METHODS="bdf2 radau2" picks the schemes (default all three).
# Binaries: target/release. Prints one row per (scheme, dt): errors of every probe column.
set -eu
cd "$(dirname "$0")/../.."
CASE=${1:-data/cases/rod-bem.toml}; shift || true
DTS=${*:-2.5e-6 5e-6 1e-5 2e-5}
W=$(mktemp -d); trap 'rm -rf "$W"' EXIT
B=target/release
printf "%-7s %-8s %-9s %-9s %-8s %s\n" scheme dt build_s MiB run_s "errors (RMS / max of the static displacement)"
for m in ${METHODS:-bdf2 radau2 radau3}; do
  for dt in $DTS; do
    t0=$(date +%s.%N)
    if ! $B/bem-assembler build "$CASE" ${SET:-} --set bem.cq=$m --set time.dt=$dt -o "$W/ops.h5" >/dev/null 2>"$W/b.log"; then
      printf "%-7s %-8s %s\n" $m $dt "build failed: $(tail -1 "$W/b.log")"; continue
    fi
    t1=$(date +%s.%N)
    $B/dem-runner run "$CASE" ${SET:-} --set bem.cq=$m --set time.dt=$dt --operators "$W/ops.h5" --out "$W/out" >/dev/null 2>"$W/r.log" || true
    t2=$(date +%s.%N)
    errs=$(grep -E "RMS" "$W/r.log" | sed 's/ of the static displacement//; s/RMS //; s/, max / \/ /' | tr '\n' ';')
    note=$(grep -c "notice: β" "$W/r.log" || true)
    printf "%-7s %-8s %-9.2f %-9.1f %-8.2f %s%s\n" $m $dt "$(echo "$t1 - $t0" | bc)" "$(du -m "$W/ops.h5" | cut -f1)" \
      "$(echo "$t2 - $t1" | bc)" "$errs" "$([ "$note" != 0 ] && echo ' (β below the stable floor)')"
  done
done
