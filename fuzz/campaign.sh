#!/usr/bin/env bash
# The fuzzing campaign: every target of fuzz/ (or those named) for RUNS executions each
# (default 1 000 000), with libFuzzer's limits set to the issue's: a run over 1 s is a hang, over
# 1 GiB of memory an out-of-memory. Seeds: fuzz/corpus/<target>/ (committed), the regressions,
# and pieces of ../shared/data (copied into fuzz/work/, never committed). Prints one line per
# target (executions, seconds, findings) and writes them to fuzz/work/report.txt; findings are in
# fuzz/artifacts/<target>/. Needs the nightly toolchain; installs cargo-fuzz if missing.
#
#   fuzz/campaign.sh [RUNS] [TARGET…]
set -euo pipefail
here="$(cd "$(dirname "$0")" && pwd)"
cd "$here"
runs="${1:-1000000}"
shift || true
targets=("$@")
if [ "${#targets[@]}" -eq 0 ]; then
  targets=(map_yaml map_image scenario_toml carmen_log scan_log stage_world rosbag_mcap ros2_cdr)
fi
command -v cargo-fuzz >/dev/null 2>&1 || cargo install cargo-fuzz --locked
shared="$here/../../shared/data"

seed() {
  local t="$1" dir="work/corpus/$1"
  mkdir -p "$dir"
  cp corpus/"$t"/* "$dir"/ 2>/dev/null || true
  cp regressions/"$t"/* "$dir"/ 2>/dev/null || true
  [ -d "$shared" ] || return 0
  case "$t" in
    map_yaml) cp "$shared"/maps/*.yaml "$dir"/ ;;
    map_image)
      # The small ones: a seed larger than -max_len would be cut anyway.
      find "$shared"/maps "$shared"/stage-worlds/bitmaps -size -64k -type f -exec cp {} "$dir"/ \; ;;
    carmen_log)
      for log in "$shared"/laser/*.log.gz; do
        name="$(basename "$log" .log.gz)"
        zcat "$log" | head -n 40 > "$dir/$name.log"
        gzip -c "$dir/$name.log" > "$dir/$name.log.gz"
      done ;;
    stage_world) cp "$shared"/stage-worlds/*.world "$shared"/stage-worlds/*.inc "$dir"/ ;;
    *) ;;
  esac
}

mkdir -p work
: > work/report.txt
for t in "${targets[@]}"; do
  seed "$t"
  log="work/$t.log"
  start=$(date +%s)
  set +e
  cargo +nightly fuzz run "$t" "work/corpus/$t" -- \
    -runs="$runs" -timeout=1 -rss_limit_mb=1024 -max_len=65536 -print_final_stats=1 >"$log" 2>&1
  status=$?
  set -e
  took=$(( $(date +%s) - start ))
  done_runs=$(grep -o 'Done [0-9]* runs' "$log" | grep -o '[0-9]*' | tail -1)
  found=$(ls "artifacts/$t" 2>/dev/null | wc -l)
  line="$t: ${done_runs:-?} executions in ${took} s, exit ${status}, findings ${found}"
  echo "$line" | tee -a work/report.txt
done
