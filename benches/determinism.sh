#!/usr/bin/env bash
# Determinism, proven (issue 21): the default run and SEEDS seeds of every shipped scenario give
# byte-identical outputs when run twice, and from a second build in another target directory;
# evaluate-merge (synthetic views, real log pieces, simulated floorplan tours) gives identical
# JSON twice. report.json is compared without its timings (wall_seconds, realtime_factor,
# slam_seconds, exchange_seconds, evaluation_seconds, millis), the harnesses' JSON without
# their per-pair millis; everything else byte for byte.
#
#   benches/determinism.sh [SEEDS]          # default 20 seeds, and a second build
#   SECOND_BUILD=0 benches/determinism.sh 2  # short form: one build, two seeds
#
# Prints one line per comparison and exits 1 at the first difference. The shared data
# (../shared/data) is used when present.
set -euo pipefail
seeds=${1:-20}
root=$(cd "$(dirname "$0")/.." && pwd)
data="$root/../shared/data"
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT

cargo build --release --quiet --manifest-path "$root/Cargo.toml"
first="$root/target/release/mrmap"
second="$first"
if [ "${SECOND_BUILD:-1}" = 1 ]; then
  CARGO_TARGET_DIR="$work/target-b" cargo build --release --quiet --manifest-path "$root/Cargo.toml"
  second="$work/target-b/release/mrmap"
fi

# JSON without its timing keys, keys sorted: what must not differ between two runs.
untimed() {
  python3 - "$1" <<'EOF'
import json, sys
TIMINGS = {"wall_seconds", "realtime_factor", "slam_seconds", "exchange_seconds",
           "evaluation_seconds", "millis", "median_ms"}
def strip(o):
    if isinstance(o, dict):
        return {k: strip(v) for k, v in o.items() if k not in TIMINGS}
    if isinstance(o, list):
        return [strip(v) for v in o]
    return o
print(json.dumps(strip(json.load(open(sys.argv[1]))), sort_keys=True))
EOF
}

same_runs() {
  local what=$1 a=$2 b=$3
  if ! diff -r --exclude report.json "$a" "$b" > "$work/diff.txt"; then
    echo "DIFFERENT $what:"; head -20 "$work/diff.txt"; exit 1
  fi
  if ! cmp -s <(untimed "$a/report.json") <(untimed "$b/report.json"); then
    echo "DIFFERENT $what: report.json beyond its timings"; exit 1
  fi
  echo "identical  $what ($(find "$a" -type f | wc -l) files)"
}

run_twice() {
  local name=$1; shift
  "$first" run "$@" --quiet --out "$work/a" > /dev/null
  "$second" run "$@" --quiet --out "$work/b" > /dev/null
  same_runs "$name" "$work/a" "$work/b"
  rm -rf "$work/a" "$work/b"
}

# The default run, as `cargo run --release` makes it.
mkdir -p "$work/d1" "$work/d2"
(cd "$work/d1" && "$first" > /dev/null 2>&1)
(cd "$work/d2" && "$second" > /dev/null 2>&1)
same_runs "default run" "$work/d1/out" "$work/d2/out"

for scenario in "$root"/worlds/*.toml; do
  for seed in $(seq 1 "$seeds"); do
    run_twice "$(basename "$scenario" .toml) seed $seed" "$scenario" --seed "$seed"
  done
done

harness_twice() {
  local name=$1; shift
  "$first" evaluate-merge "$@" --json "$work/h1.json" > /dev/null 2>&1
  "$second" evaluate-merge "$@" --json "$work/h2.json" > /dev/null 2>&1
  if ! cmp -s <(untimed "$work/h1.json") <(untimed "$work/h2.json"); then
    echo "DIFFERENT evaluate-merge $name"; exit 1
  fi
  echo "identical  evaluate-merge $name"
}
harness_twice "synthetic seed 1" --seed 1
if [ -d "$data/laser" ]; then harness_twice "--logs seed 1" --logs "$data/laser" --seed 1; fi
if [ -d "$data/maps" ]; then harness_twice "--floorplans seed 1" --floorplans "$data/maps" --seed 1; fi
echo "all identical"
