#!/bin/sh
# The non-conforming interface (issue 14, docs/mortar.md) side by side: the coupled cavity at
# D_ref = 10 cm (127 interface particles 0.097 m apart) with its conforming interface and with
# BEM elements of 0.2 and 0.4 m (2 and 4 times the spacing). One line per interface: BEM nodes,
# the errors of A and C (RMS / max, % of the static wall displacement), assembly seconds,
# operator file MiB and run seconds. Each build runs alone, one after the other, so the times
# compare. About 1 minute on 2 cores. Run from the repository root after `cargo build --release`.
# CASE=... and SET="--set key=value ..." change the case (e.g. SET="--set bem.cq=radau2 --set bem.dt=3e-3").
set -eu
case=${CASE:-data/cases/cavity-coupled-10cm.toml}
bin=target/release
out=${OUT:-out/mortar-interface}
mkdir -p "$out"
for el in conforming 0.2 0.4; do
  set -- ${SET:-}
  [ "$el" = conforming ] || set -- "$@" --set geometry.element_length=$el
  log=$($bin/bem-assembler build "$case" -o "$out/$el.h5" --force --no-g-h "$@" 2>&1)
  nodes=$(echo "$log" | sed -n 's/.*coupled: \([0-9]*\) interface nodes.*/\1/p; s/.*projected onto \([0-9]*\) BEM nodes.*/\1/p')
  secs=$(echo "$log" | sed -n 's/^assembled in \([0-9.]*\) s; wrote .* (\([0-9.]*\) MiB)$/\1 s, \2 MiB/p')
  run=$($bin/dem-runner run "$case" --operators "$out/$el.h5" --out "$out/run-$el" --set output.frames=0 "$@" 2>&1)
  a=$(echo "$run" | sed -n 's/^A.ur: RMS \([0-9.]*\) %, max \([0-9.]*\) %.*/\1 \/ \2/p')
  c=$(echo "$run" | sed -n 's/^C.ux: RMS \([0-9.]*\) %, max \([0-9.]*\) %.*/\1 \/ \2/p')
  t=$(echo "$run" | sed -n 's/.* steps in \([0-9.]*\) s .*/\1 s/p')
  echo "$el: $nodes BEM nodes; A $a %; C $c %; assembly $secs; run $t"
done
