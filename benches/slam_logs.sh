#!/usr/bin/env bash
# The SLAM on every CARMEN log of a folder, each perturbed with a quarter of the default odometry
# noise (or NOISE) for several seeds (issue 17's campaign): one line per run with the ATE (unaligned, then
# after the rigid fit to the reference), the RPE over 1 m, the time per scan and how far apart the
# passes' walls lie (slam.json's consistency, mean cm, at the SLAM's poses / the log's), then the medians
# and the worst. KEEP=DIR keeps every run's outputs there.
#
#   benches/slam_logs.sh [SEEDS] [LOG_DIR]    # default seeds 3 4 5, ../shared/data/laser
#   MRMAP=path/to/mrmap benches/slam_logs.sh  # another build (a baseline)
#   NOISE=0.05,0.01,0.05,0.01 benches/slam_logs.sh  # another odometry noise (this one: the default)
set -euo pipefail
cd "$(dirname "$0")/.."
seeds=${1:-"3 4 5"}
logs=${2:-../shared/data/laser}
bin=${MRMAP:-}
if [ -z "$bin" ]; then
  cargo build --release --quiet --bin mrmap
  bin=target/release/mrmap
fi
noise=${NOISE:-0.0125,0.0025,0.0125,0.0025}
if [ -n "${KEEP:-}" ]; then
  work=$KEEP; mkdir -p "$work"
else
  work=$(mktemp -d)
  trap 'rm -rf "$work"' EXIT
fi
jobs=()
shopt -s nullglob
for log in "$logs"/*.log.gz; do
  for seed in $seeds; do
    jobs+=("$log $seed")
  done
done
if [ "${#jobs[@]}" -eq 0 ]; then
  echo "slam_logs.sh: no *.log.gz in $logs" >&2
  exit 2
fi
printf '%s\n' "${jobs[@]}" | xargs -P "$(nproc)" -L 1 bash -c '
  name=$(basename "$0" .log.gz); out="'"$work"'/$name-$1"
  "'"$bin"'" slam "$0" --odom-noise '"$noise"' --seed "$1" --out "$out" > "$out.txt" 2>&1 || true
  ate=$(awk "/^slam /{print \$3}" "$out.txt")
  aligned=$(awk "/^aligned /{print \$3}" "$out.txt")
  rpe=$(awk "/^slam /{print \$7}" "$out.txt")
  ms=$(awk "/ms per scan/{print \$(NF-8)}" "$out.txt")
  passes=$(awk "/^passes/{s=\$(NF-2)} /^ +reference/{r=\$(NF-2)} END{if (s) print s \"/\" r}" "$out.txt")
  near=$(awk "/^neighbours/{s=\$3; r=\$6; c=\$(NF-3)} END{if (s) print s \"/\" r \" closer \" c}" "$out.txt")
  echo "$name seed $1 ATE ${ate:-failed} aligned ${aligned:-failed} RPE ${rpe:-failed} ms/scan ${ms:-failed} passes-cm(slam/log) ${passes:--} neighbours-cm(slam/log) ${near:--}"' | sort | tee "$work/all.txt"
for column in 5:ATE 7:aligned-ATE 9:RPE-1m 11:ms-per-scan; do
  awk -v c="${column%%:*}" '{print $c}' "$work/all.txt" | sort -g | awk -v label="${column#*:}" '
    {a[NR]=$1} END {printf "runs %d, %s median %.3f, worst %.3f\n", NR, label, a[int((NR+1)/2)], a[NR]}'
done
