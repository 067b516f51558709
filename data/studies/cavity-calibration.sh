#!/bin/sh
# Calibrates f_e of the coupled cavity (paper §4.2, Table 2) for D_ref = 35 ... 10 cm and three
# packing seeds each, against the wall displacement A over 0-0.6 s, and prints one line per
# packing: D_ref, seed, f_e and the RMS / max error of A (of the static displacement). The
# operators are assembled once per D_ref into a store (the interface does not depend on the
# seed). About 25 minutes on 2 cores. Run from the repository root after `cargo build --release`.
set -eu
store=${STORE:-out/operator-cache}
bin=target/release
for d in 35 30 25 20 15 10; do
  case=data/cases/cavity-coupled-${d}cm.toml
  id=$($bin/bem-assembler build "$case" --store "$store" --no-g-h 2>/dev/null | tail -n 1)
  for seed in 1 2 3; do
    best=$($bin/dem-runner calibrate "$case" --operators "$store/$id.h5" --range 3,50 --probe A \
      --tolerance 3e-3 --set packing.seed=$seed 2>&1 | grep '^best after')
    echo "D_ref $d cm, seed $seed: $best"
  done
done
