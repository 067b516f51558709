#!/bin/sh
# Calibrates f_e of the coupled irregular rods (paper §4.1, Table 1) for D_ref = 12.5, 5, 2.5
# and 1.25 cm against the free-end displacement over 0-5 ms (the paper's observation), and
# prints one line per pack: D_ref, f_e and the RMS / max error of the tip. The regular packs
# need no calibration (f_e = 2 / D_ref). About 30 minutes on 2 cores (the 1.25 cm pack:
# 10^4 steps of 5e-7 s, its bracket capped at 0.875 x 2 / D_ref, where Δt / Δt_cr nears 1). Run from the repository root after `cargo build --release`.
set -eu
store=${STORE:-out/operator-cache}
bin=target/release
for d in 12.5 5 2.5 1.25; do
  case=data/cases/rod-coupled-irregular-${d}cm.toml
  regular=$(awk -v d="$d" 'BEGIN { print 2 / (d / 100) }')
  hi=2; [ "$d" = 1.25 ] && hi=0.875
  id=$($bin/bem-assembler build "$case" --store "$store" --no-g-h 2>/dev/null | tail -n 1)
  best=$($bin/dem-runner calibrate "$case" --operators "$store/$id.h5" --probe tip --tolerance 3e-3 \
    --range "$(awk -v r="$regular" -v h="$hi" 'BEGIN { print 0.3 * r "," h * r }')" 2>&1 | grep '^best after')
  echo "D_ref $d cm: $best"
done
