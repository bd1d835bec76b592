#!/usr/bin/env bash
# Bad input, end to end (issue 21): each kind of broken file, flag or placement handed to the
# commands that read it, with the exit code and the first line the program said. Every row must
# exit 2 (1 for an output that cannot be written) with the file or flag named, and write nothing.
# Prints a Markdown table; exits 1 if a row panicked, exited otherwise, or left an output behind.
#
#   benches/bad_inputs.sh [MRMAP]      # default: target/release/mrmap (built if missing)
set -uo pipefail
root=$(cd "$(dirname "$0")/.." && pwd)
mrmap=${1:-$root/target/release/mrmap}
[ -x "$mrmap" ] || cargo build --release --quiet --manifest-path "$root/Cargo.toml"
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
cd "$work"
data="$root/../shared/data"

# Good pieces to break.
"$mrmap" run arena1-two --duration 2 --out good --quiet --bag good.mcap >/dev/null
cp good/robots/robot_0/map.yaml map.yaml
cp good/robots/robot_0/map.pgm map.pgm
printf 'seed = 1\nduration = 2\nworld = { image = "%s/worlds/arena1.png", resolution = 0.01 }\n' "$root" > base.toml
robot='[[robots]]\nname = "a"\nstart = { x = 1.0, y = 1.0, theta_deg = 0 }\n'

status=0
echo "| # | what | command | exit | first line |"
echo "|---|---|---|---|---|"
n=0
try() {
  local what="$1" expect="$2"
  shift 2
  n=$((n + 1))
  rm -rf out
  local err code
  err=$("$@" 2>&1 >/dev/null)
  code=$?
  local first
  first=$(printf '%s\n' "$err" | grep -v '^warning' | head -n 1 | cut -c1-150)
  local verdict=""
  if printf '%s' "$err" | grep -q panicked || [ "$code" != "$expect" ] || [ -e out ] || ls -a | grep -q '\.partial-\|\.tmp-'; then
    verdict=" **FAILED**"
    status=1
  fi
  local shown="${*#"$mrmap"}"
  echo "| $n | $what$verdict | \`mrmap${shown#"$mrmap"}\` | $code | ${first//|/\\|} |"
}

# mrmap run
try "scenario file missing" 2 "$mrmap" run nothing.toml --out out
printf 'seed = [1\n' > bad.toml
try "scenario not TOML" 2 "$mrmap" run bad.toml --out out
{ cat base.toml; printf "$robot"; } | sed 's/resolution = 0.01/resolution = nan/' > nan.toml
try "NaN in a scenario" 2 "$mrmap" run nan.toml --out out
{ cat base.toml; printf '[[robots]]\nname = "a"\nstart = { x = 2.845, y = 2.955, theta_deg = 0 }\n'; } > wall.toml
try "robot inside a wall" 2 "$mrmap" run wall.toml --out out
{ cat base.toml; printf "$robot"; printf "$robot"; } > twice.toml
try "two robots of one name" 2 "$mrmap" run twice.toml --out out
{ sed 's|image = "[^"]*"|image = "nowhere.png"|' base.toml; printf "$robot"; } > noimage.toml
try "world image missing" 2 "$mrmap" run noimage.toml --out out
echo "not an image" > fake.png
{ sed 's|image = "[^"]*"|image = "fake.png"|' base.toml; printf "$robot"; } > fakeimage.toml
try "world image not an image" 2 "$mrmap" run fakeimage.toml --out out
{ sed 's/^duration = 2/dt = 5\nduration = 2/' base.toml; printf "$robot"; } > dt.toml
try "time step over 1 s" 2 "$mrmap" run dt.toml --out out
try "unknown built-in scenario" 2 "$mrmap" run arena9 --out out
try "negative --duration" 2 "$mrmap" run arena1-two --duration -1 --out out
mkdir -p thesis && echo work > thesis/chapter.tex
try "--out a folder of something else" 2 "$mrmap" run arena1-two --duration 1 --out thesis
try "--bag not .mcap" 2 "$mrmap" run arena1-two --duration 1 --out out --bag run.bag
# mrmap convert
try "convert a non-worldfile" 2 "$mrmap" convert base.toml --out out
printf 'floorplan ( bitmap "x.png"\n' > syntax.world
try "worldfile syntax error" 2 "$mrmap" convert syntax.world --out out
printf 'include "missing.inc"\n' > include.world
try "worldfile include missing" 2 "$mrmap" convert include.world --out out
printf 'define floorplan model ( )\nfloorplan ( bitmap "missing.png" size [10 10 1] )\n' > bitmap.world
try "floorplan bitmap missing" 2 "$mrmap" run bitmap.world --out out
# mrmap merge
try "merge one map" 2 "$mrmap" merge map.yaml --out out/m.yaml
try "map YAML missing" 2 "$mrmap" merge map.yaml nowhere.yaml --out out/m.yaml
grep -v resolution map.yaml > nores.yaml
try "map YAML without resolution" 2 "$mrmap" merge map.yaml nores.yaml --out out/m.yaml
sed 's/map.pgm/gone.pgm/' map.yaml > gone.yaml
try "map image missing" 2 "$mrmap" merge map.yaml gone.yaml --out out/m.yaml
head -c 5000 /dev/urandom > noise.pgm
sed 's/map.pgm/noise.pgm/' map.yaml > noise.yaml
try "map image is noise" 2 "$mrmap" merge map.yaml noise.yaml --out out/m.yaml
python3 - <<'EOF'
import struct, zlib
w = h = 20000
row = b"\x00" + b"\xff" * w
comp = zlib.compressobj(9)
data = b"".join(comp.compress(row) for _ in range(h)) + comp.flush()
def chunk(t, d):
    return struct.pack(">I", len(d)) + t + d + struct.pack(">I", zlib.crc32(t + d) & 0xffffffff)
png = b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", struct.pack(">IIBBBBB", w, h, 8, 0, 0, 0, 0)) + chunk(b"IDAT", data) + chunk(b"IEND", b"")
open("huge.png", "wb").write(png)
EOF
printf 'image: huge.png\nresolution: 0.05\norigin: [0, 0, 0]\nnegate: 0\noccupied_thresh: 0.65\nfree_thresh: 0.196\n' > huge.yaml
try "20000 × 20000 PNG" 2 "$mrmap" merge map.yaml huge.yaml --out out/m.yaml
printf 'P2\n16 16\n255\n' > empty.pgm; for _ in $(seq 256); do printf '254 '; done >> empty.pgm
sed 's/map.pgm/empty.pgm/' map.yaml > empty.yaml
try "map without walls" 2 "$mrmap" merge map.yaml empty.yaml --out out/m.yaml
try "malformed --hint" 2 "$mrmap" merge map.yaml map.yaml --out out/m.yaml --hint 0,1,x
try "bag topic missing" 2 "$mrmap" merge good.mcap:/robot_7/map map.yaml --out out/m.yaml
try "bag topic of the wrong type" 2 "$mrmap" merge good.mcap:/robot_0/scan map.yaml --out out/m.yaml
# mrmap score
try "truth missing" 2 "$mrmap" score map.yaml --truth nowhere.yaml
try "malformed --pose" 2 "$mrmap" score map.yaml --truth map.yaml --pose 1,2
# mrmap slam
printf 'FLASER 3 1.0 x 1.0 0 0 0 0 0 0 1.0 host 1.0\n' > broken.log
try "CARMEN line malformed" 2 "$mrmap" slam broken.log --out out
printf 'ODOM 0 0 0 0 0 0 1.0 host 1.0\n' > nolaser.log
try "log without laser lines" 2 "$mrmap" slam nolaser.log --out out
head -c 50000000 /dev/zero | gzip -c > bomb.log.gz
try "gzip bomb over --max-log-bytes" 2 "$mrmap" slam bomb.log.gz --out out --max-log-bytes 1000000
try "line over --max-line-bytes" 2 "$mrmap" slam bomb.log.gz --out out --max-line-bytes 1000
try "bag with several scan topics" 2 "$mrmap" slam good.mcap --out out
head -c 100000 good.mcap > cut.mcap
try "bag cut short" 2 "$mrmap" slam cut.mcap --out out
try "--scan naming another type" 2 "$mrmap" slam good.mcap --scan /robot_0/odom --out out
try "--scan on a CARMEN log" 2 "$mrmap" slam broken.log --scan /scan --out out
try "--resolution 0" 2 "$mrmap" slam broken.log --resolution 0 --out out
try "--odom-noise malformed" 2 "$mrmap" slam broken.log --odom-noise 1,2 --out out
# mrmap evaluate-merge, view
try "--ambiguity-ratio outside (0, 1]" 2 "$mrmap" evaluate-merge --ambiguity-ratio 2
try "view with a --global map over --max-cells" 2 "$mrmap" view arena1-two --global huge.yaml
exit $status
