#!/usr/bin/env bash
# Four random rigs (other wires, syrups, cameras and DAQs), each of one
# kappa0, run through the pipeline and put side by side by `spaghetti
# study`: what tests/study.rs checks, kept on disk to look at.
#   scripts/study-example.sh DIR     (about a minute; DIR must not exist)
set -euo pipefail
dir=${1:?usage: scripts/study-example.sh DIR}
bin=${SPAGHETTI:-target/release/spaghetti}
[ -x "$bin" ] || cargo build --release
mkdir "$dir"
outs=()
for pair in 11:0.001 12:0.01 13:0.05 14:0.2; do
  seed=${pair%%:*}; k=${pair##*:}
  "$bin" synth --random-rig --seed "$seed" --out "$dir/draw$seed" > /dev/null
  # The rig as drawn, every run at kappa0 = k, three repeats at four
  # speeds: 1, 3, 4 and 5 times the slowest.
  python3 - "$dir/draw$seed/synth.toml" "$k" > "$dir/rig$seed.synth.toml" <<'PY'
import re, sys
text = open(sys.argv[1]).read()
k = float(sys.argv[2])
u = float(re.search(r"speeds_mm_s = \[([0-9.e+-]+)", text).group(1))
text = re.sub(r"speeds_mm_s = \[.*\]", "speeds_mm_s = [%r, %r, %r, %r]" % (u, 3 * u, 4 * u, 5 * u), text)
text = re.sub(r"repeats = \d+", "repeats = 3", text)
text = re.sub(r"kappa0_range = \[.*\]", "kappa0_range = [%r, %r]" % (k, k), text)
print(text, end="")
PY
  rm -r "$dir/draw$seed"
  "$bin" synth --seed "$seed" --config "$dir/rig$seed.synth.toml" --out "$dir/rig$seed" > /dev/null
  "$bin" run --config /dev/null --data "$dir/rig$seed" --out "$dir/out$seed" > /dev/null 2>&1 || true
  outs+=("$dir/out$seed")
done
"$bin" study "${outs[@]}" --out "$dir/study"
