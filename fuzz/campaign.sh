#!/usr/bin/env bash
# The fuzzing campaign: every target of fuzz/ (or those named) for RUNS executions each
# (default 1 000 000), with libFuzzer's limits set to the issue's: a run over 1 s is a hang, over
# 1 GiB of memory an out-of-memory. Seeds: fuzz/corpus/<target>/ (committed), the regressions,
# and pieces of ../shared/data (copied into fuzz/work/, never committed). Prints one line per
# target (executions, seconds, findings) and appends them to fuzz/work/report.txt; findings are
# in fuzz/artifacts/<target>/. Needs the nightly toolchain; installs cargo-fuzz if missing.
# MAX_SECONDS=N stops each target after N seconds if RUNS are not done by then. Two campaigns on
# different targets may run at once (one per core).
#
#   fuzz/campaign.sh [RUNS] [TARGET…]
#   MAX_SECONDS=300 fuzz/campaign.sh 1000000 map_yaml map_image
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
        # head closes the pipe early: zcat's SIGPIPE is expected here.
        { zcat "$log" | head -n 40 > "$dir/$name.log"; } || true
        gzip -c "$dir/$name.log" > "$dir/$name.log.gz"
      done ;;
    stage_world) cp "$shared"/stage-worlds/*.world "$shared"/stage-worlds/*.inc "$dir"/ ;;
    *) ;;
  esac
}

mkdir -p work
max_time=()
[ -n "${MAX_SECONDS:-}" ] && max_time=(-max_total_time="$MAX_SECONDS")
for t in "${targets[@]}"; do
  seed "$t"
  log="work/$t.log"
  start=$(date +%s)
  set +e
  cargo +nightly fuzz run "$t" "work/corpus/$t" -- \
    -runs="$runs" "${max_time[@]}" -timeout=1 -rss_limit_mb=1024 -max_len=65536 \
    -print_final_stats=1 >"$log" 2>&1
  status=$?
  set -e
  took=$(( $(date +%s) - start ))
  done_runs=$(grep -o 'Done [0-9]* runs' "$log" | grep -o '[0-9]*' | tail -1 || true)
  # Stopped by the time limit, libFuzzer reports its count in the final stats instead.
  [ -n "$done_runs" ] || done_runs=$(grep -o 'stat::number_of_executed_units: *[0-9]*' "$log" | grep -o '[0-9]*$' | tail -1 || true)
  found=$(ls "artifacts/$t" 2>/dev/null | wc -l)
  line="$(date -u +%FT%TZ) $t: ${done_runs:-?} executions in ${took} s, exit ${status}, findings ${found}"
  echo "$line" | tee -a work/report.txt
done
