#!/usr/bin/env bash
# Proof that a change moved code without changing what it computes:
# `spaghetti run` on data-samples with the default pipeline.toml, once with
# the binary BASE and once with the binary NEW, every output compared byte
# for byte. provenance.json and report.html are compared without what must
# differ between two runs (the stage timings, the date, the out folder's path).
#
#   scripts/same-outputs.sh BASE_BINARY [NEW_BINARY]
#
# NEW_BINARY defaults to target/release/spaghetti (build it first). Exit 0
# when every output is the same, 1 otherwise (the differing files listed).
set -euo pipefail
cd "$(dirname "$0")/.."
base=${1:?usage: scripts/same-outputs.sh BASE_BINARY [NEW_BINARY]}
new=${2:-target/release/spaghetti}
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
"$base" run --out "$work/base" >"$work/base.log" 2>&1 || true
"$new" run --out "$work/new" >"$work/new.log" 2>&1 || true
strip() {
    python3 - "$1" <<'PY'
import json, sys
p = json.load(open(sys.argv[1]))
for k in ("stage_times_s", "total_s"):
    p.pop(k, None)
p.get("config", {}).pop("out", None)
print(json.dumps(p, indent=1, sort_keys=True))
PY
}
status=0
files=$( (cd "$work/base" && find . -type f; cd "$work/new" && find . -type f) | sort -u)
for f in $files; do
    if [[ $f == ./provenance.json ]]; then
        if ! diff <(strip "$work/base/$f") <(strip "$work/new/$f") >/dev/null; then
            echo "differs: $f"; status=1
        fi
    elif [[ $f == ./report.html ]]; then
        # The stamp line (date, out folder) aside.
        if ! diff <(grep -v 'class="stamp"' "$work/base/$f") <(grep -v 'class="stamp"' "$work/new/$f") >/dev/null; then
            echo "differs: $f"; status=1
        fi
    elif ! cmp -s "$work/base/$f" "$work/new/$f"; then
        echo "differs: $f"; status=1
    fi
done
n=$(echo "$files" | wc -l)
if [[ $status == 0 ]]; then echo "all $n outputs identical"; else echo "outputs differ"; fi
exit $status
