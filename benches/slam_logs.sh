#!/usr/bin/env bash
# The SLAM on every CARMEN log of a folder, each perturbed with a quarter of the default odometry
# noise for several seeds (issue 17's campaign): one line per run with the ATE, then the median
# and the worst.
#
#   benches/slam_logs.sh [SEEDS] [LOG_DIR]    # default seeds 3 4 5, ../shared/data/laser
#   MRMAP=path/to/mrmap benches/slam_logs.sh  # another build (a baseline)
set -euo pipefail
cd "$(dirname "$0")/.."
seeds=${1:-"3 4 5"}
logs=${2:-../shared/data/laser}
bin=${MRMAP:-}
if [ -z "$bin" ]; then
  cargo build --release --quiet --bin mrmap
  bin=target/release/mrmap
fi
noise=0.0125,0.0025,0.0125,0.0025
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
jobs=()
for log in "$logs"/*.log.gz; do
  for seed in $seeds; do
    jobs+=("$log $seed")
  done
done
printf '%s\n' "${jobs[@]}" | xargs -P "$(nproc)" -L 1 bash -c '
  name=$(basename "$0" .log.gz); out="'"$work"'/$name-$1"
  "'"$bin"'" slam "$0" --odom-noise '"$noise"' --seed "$1" --out "$out" > "$out.txt" 2>&1 || true
  ate=$(awk "/^slam /{print \$3}" "$out.txt")
  echo "$name seed $1 ATE ${ate:-failed}"' | sort | tee "$work/all.txt"
awk '{print $5}' "$work/all.txt" | sort -g | awk '{a[NR]=$1} END {printf "runs %d, median ATE %.3f m, worst %.3f m\n", NR, a[int((NR+1)/2)], a[NR]}'
