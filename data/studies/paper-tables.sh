#!/bin/sh
# The paper's Tables 1-2 in their layout, over several packs per size: for each D_ref, f_e
# calibrated on each pack alone, their mean and spread (standard deviation), and the ensemble
# calibration (the f_e that minimises the mean RMS error over the packs, `calibrate --seeds`)
# with its mean and worst errors. Table 2: the coupled cavity, three packs per size, against A
# over 0-0.6 s. Table 1: the coupled irregular rod, five packs per size, against the tip over
# 0-5 ms. Writes out/studies/table-2-cavity.md and table-1-rod.md and prints them.
#
#   data/studies/paper-tables.sh cavity        # about 50 minutes on 2 cores
#   data/studies/paper-tables.sh rod [SIZES]   # SIZES default "12.5 5 2.5 1.25"; the 1.25 cm
#                                              # rod alone takes hours (1e4 steps per run)
# Run from the repository root after `cargo build --release`. A small instance (what the
# test runs): SIZES="35" SEEDS=1..2 SET="time.duration=0.1" OUT=DIR data/studies/paper-tables.sh cavity
set -eu
store=${STORE:-out/operator-cache}
bin=${BIN:-target/release}
outdir=${OUT:-out/studies}
mkdir -p "$outdir"
# Extra overrides of every run (SET="key=value ..."), as --set arguments.
sets=""
for kv in ${SET:-}; do sets="$sets --set $kv"; done

# One line of a table from the calibrate --seeds output on stdin: D_ref, per-pack f_e, mean ±
# spread, ensemble f_e, mean RMS, worst max.
row() {
  awk -v d="$1" '
    /^seed [0-9]+: best/ { split($0, a, "best contact.f_e = "); split(a[2], b, " "); packs = packs (packs ? ", " : "") b[1] }
    /^ensemble of/ {
      match($0, /contact.f_e = [0-9.]+/); ens = substr($0, RSTART + 14, RLENGTH - 14)
      match($0, /mean RMS [0-9.]+ %/); rms = substr($0, RSTART + 9, RLENGTH - 11)
      match($0, /worst max [0-9.]+ %/); mx = substr($0, RSTART + 10, RLENGTH - 12)
      match($0, /optima [0-9.]+ ± [0-9.]+/); opt = substr($0, RSTART + 7, RLENGTH - 7)
    }
    END { printf "| %s cm | %s | %s | %s | %s %% | %s %% |\n", d, packs, opt, ens, rms, mx }'
}

header='| D_ref | f_e per pack (seeds 1..n) | mean ± spread | ensemble f_e | mean RMS | worst max |
|---|---|---|---|---|---|'

case "${1:-}" in
  cavity)
    out=$outdir/table-2-cavity.md
    printf '# Table 2 layout: coupled cavity, 3 packs per size, A over 0-0.6 s (errors of the static displacement)\n\n%s\n' "$header" > "$out"
    for d in ${SIZES:-35 30 25 20 15 10}; do
      c=data/cases/cavity-coupled-${d}cm.toml
      # shellcheck disable=SC2086 # $sets is a list of words
      id=$($bin/bem-assembler build "$c" --store "$store" --no-g-h $sets 2>/dev/null | tail -n 1)
      # shellcheck disable=SC2086
      $bin/dem-runner calibrate "$c" --operators "$store/$id.h5" --range 3,50 --probe A \
        --tolerance 3e-3 --seeds "${SEEDS:-1..3}" $sets 2>&1 | row "$d" >> "$out"
    done
    ;;
  rod)
    out=$outdir/table-1-rod.md
    printf '# Table 1 layout: coupled irregular rod, 5 packs per size, tip over 0-5 ms (errors of the static end displacement)\n\n%s\n' "$header" > "$out"
    for d in ${2:-${SIZES:-12.5 5 2.5 1.25}}; do
      c=data/cases/rod-coupled-irregular-${d}cm.toml
      regular=$(awk -v d="$d" 'BEGIN { print 2 / (d / 100) }')
      hi=2; [ "$d" = 1.25 ] && hi=0.875
      # shellcheck disable=SC2086
      id=$($bin/bem-assembler build "$c" --store "$store" --no-g-h $sets 2>/dev/null | tail -n 1)
      # shellcheck disable=SC2086
      $bin/dem-runner calibrate "$c" --operators "$store/$id.h5" --probe tip --tolerance 3e-3 --seeds "${SEEDS:-1..5}" $sets \
        --range "$(awk -v r="$regular" -v h="$hi" 'BEGIN { print 0.3 * r "," h * r }')" 2>&1 | row "$d" >> "$out"
    done
    ;;
  *)
    echo "usage: $0 cavity | rod [SIZES]" >&2
    exit 2
    ;;
esac
cat "$out"
