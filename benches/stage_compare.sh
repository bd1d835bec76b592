#!/usr/bin/env bash
# Runs the `stage_compare` benchmark and prints mrmap's real-time factor on Stage's simple.world
# beside Stage 4.3's (headless, one thread, on this kind of machine), as ratios.
set -euo pipefail
cd "$(dirname "$0")/.."
cargo bench --bench stage_compare -- "$@" >/dev/null 2>&1
python3 - <<'PY'
import json, pathlib
stage = {180: {1: 596, 3: 309, 10: 75, 100: 4.3, 1000: 0.19},
         360: {1: 427, 3: 169, 10: 46, 100: 2.5, 1000: 0.12}}
root = pathlib.Path("target/criterion/stage_simple_world_one_second")
print(f"{'samples':>7} {'robots':>6} {'mrmap':>10} {'Stage':>8} {'ratio':>7}")
for samples, table in stage.items():
    for robots, theirs in table.items():
        f = root / f"{samples}_samples" / str(robots) / "new" / "estimates.json"
        if not f.exists():
            continue
        seconds = json.loads(f.read_text())["mean"]["point_estimate"] / 1e9
        ours = 1.0 / seconds
        print(f"{samples:>7} {robots:>6} {ours:>9.1f}x {theirs:>7}x {ours / theirs:>6.1f}x")
PY
