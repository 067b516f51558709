#!/bin/sh
# The four histories of issue 15 side by side (docs/fast-history.md, "A decimated tail"): the
# coupled cavity at D_ref = 20 cm over 2.4 s (N = 2400) built and run with bem.history =
# "direct", "fast" (near window and 16 poles) and "decimated" (near window and one lag in d).
# One line per history: the operator file's MiB, the run's BEM seconds (its summary's `bem`)
# and of them the history's (`run.history.seconds`: its making, sums and internal points),
# peak RSS, and the largest difference of A.ur, B.ur and C.ux from the direct run's, over
# each column's largest value. Runs one after the other, REPEAT times (default 3) for medians;
# about 2 minutes per round on 2 cores. Run from the repository root after
# `cargo build --release`; needs python3 with numpy (target/pyenv has it after `make test`).
# CASE=..., DURATION=... and SET="--set key=value ..." change the case; BIN=dir takes another
# build's binaries (to compare two builds).
set -eu
case=${CASE:-data/cases/cavity-coupled-20cm.toml}
duration=${DURATION:-2.4}
bin=${BIN:-target/release}
out=${OUT:-out/fast-histories}
py=${PYTHON:-target/pyenv/bin/python}
[ -x "$py" ] || py=python3
mkdir -p "$out"
# The settings of each history.
settings() {
  case $1 in
    single) echo "--set bem.history=\"decimated\" --set bem.history_precision=\"f32\"" ;;
    *) echo "--set bem.history=\"$1\"" ;;
  esac
}
for h in direct fast decimated single; do
  eval "$bin/bem-assembler build \"$case\" -o \"$out/$h.h5\" --force --no-g-h --set time.duration=$duration \
    $(settings $h) ${SET:-}" 2>&1 | grep -E "^(fast|decimated) history|^single|^assembled" || true
done
for round in $(seq "${REPEAT:-3}"); do
  for h in direct fast decimated single; do
    rss=$( { eval "/usr/bin/time -f %M $bin/dem-runner run \"$case\" --operators \"$out/$h.h5\" --out \"$out/run-$h\" \
      --set time.duration=$duration --set output.frames=0 $(settings $h) ${SET:-}" >/dev/null; } 2>&1 | tail -1)
    "$py" - "$out" "$h" "$rss" <<'EOF'
import json, os, sys
import numpy as np
out, h, rss = sys.argv[1:]
mib = os.path.getsize(f"{out}/{h}.h5") / 2**20
run = json.load(open(f"{out}/run-{h}/summary.json"))["run"]
bem, hist = run["coupled"]["bem"], run["history"]
line = f"{h}: file {mib:.1f} MiB, BEM {bem:.3f} s (history {hist['seconds']:.3f}: made {hist['made_seconds']:.3f}, sums {hist['sums_seconds']:.3f}, internal points {hist['internal_seconds']:.3f}), peak RSS {int(rss) / 1024:.0f} MB"
if h != "direct":
    a = np.genfromtxt(f"{out}/run-direct/probes.csv", delimiter=",", names=True)
    b = np.genfromtxt(f"{out}/run-{h}/probes.csv", delimiter=",", names=True)
    diffs = [np.abs(a[c] - b[c]).max() / np.abs(a[c]).max() for c in ("Aur", "Bur", "Cux")]
    line += "; vs direct A %.1e, B %.1e, C.ux %.1e" % tuple(diffs)
print(line)
EOF
  done
done
