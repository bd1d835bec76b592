"""End-to-end latency, CPU and memory of `mrmap merge-node` with N robots publishing on DDS.

  python benches/merge_node_latency.py --mrmap target/release/mrmap --robots 8 --seconds 600

Eclipse Cyclone DDS (Python binding) plays N robots. Each publishes, once a second with its own
phase, a 544 x 544 map at 0.04 m: a window of the Willow Garage map (../shared/data), the N
windows in a row 120 cells apart (so neighbours overlap by 78 %), each growing from 60 % to all of
its cells known over the run, as a robot's map does. A strip along each map's bottom edge is
unknown in every map except for a marker in the first 120 columns, which only that robot's map
covers: the map's version number in 3 x 3-cell bits. Python listens to the node's `/map` and
`/tf`, finds each robot's marker in every merged map through the frame the node publishes for
it, and so knows which version of each robot's map a merged map holds.

Latency of a publication: from the publisher's write returning to the first merged map that
holds that version or a later one, counted once the robot is joined (its first frame on /tf);
the time to join is reported apart. CPU: the node's user + system time over the run, per merged
map it published. Memory: the node's resident set every 10 s, and its peak.
Prints one JSON object; --json writes it too.
"""

import argparse
import json
import math
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
from cyclonedds.domain import DomainParticipant
from cyclonedds.pub import DataWriter
from cyclonedds.sub import DataReader
from cyclonedds.topic import Topic

sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "tests" / "ros2"))
from mapwire import LATCHED, TF, OccupancyGrid, TFMessage, grid  # noqa: E402

SIZE = 544
RESOLUTION = 0.04
SPACING = 120
STRIP = 8
BITS = 12
BIT_COLUMNS = [4 + 6 * b for b in range(BITS + 2)]  # a 1 on either side frames the number


def willow(shared):
    """The Willow Garage map at 0.04 m as ROS cells (-1, 0, 100), long side along x."""
    raw = (shared / "data/maps/willow-full.pgm").read_bytes()
    fields, at = [], 0
    while len(fields) < 4:
        while raw[at : at + 1].isspace():
            at += 1
        if raw[at : at + 1] == b"#":
            at = raw.index(b"\n", at)
            continue
        end = at
        while not raw[end : end + 1].isspace():
            end += 1
        fields.append(raw[at:end])
        at = end
    width, height = int(fields[1]), int(fields[2])
    pixels = np.frombuffer(raw[at + 1 : at + 1 + width * height], np.uint8).reshape(height, width)
    # Rows from the bottom (ROS order), then the axes swapped so x runs along the 58.7 m side:
    # the building mirrored, which is as good a building for this.
    pixels = pixels[::-1].T
    cells = np.full(pixels.shape, -1, np.int8)
    cells[pixels < 100] = 100
    cells[pixels > 230] = 0
    scale = 0.1 / RESOLUTION
    rows = (np.arange(int(pixels.shape[0] * scale)) / scale).astype(int)
    cols = (np.arange(int(pixels.shape[1] * scale)) / scale).astype(int)
    return cells[rows][:, cols]


def windows(world, robots):
    """Each robot's window (rows: the cells' y, columns: x) and its offset in cells along x."""
    needed = SPACING * (robots - 1) + SIZE
    assert world.shape[1] >= needed, f"willow holds {world.shape[1]} cells, {needed} needed"
    row0 = (world.shape[0] - SIZE) // 2
    out = []
    for k in range(robots):
        x0 = (world.shape[1] - needed) // 2 + k * SPACING
        out.append((world[row0 : row0 + SIZE, x0 : x0 + SIZE].copy(), x0))
    return out


def revealed(window, share):
    """The window with only the cells within `share` of its half-diagonal from the centre known."""
    rows, cols = np.indices(window.shape)
    reach = share * 0.5 * math.hypot(*window.shape)
    known = np.hypot(rows - SIZE / 2, cols - SIZE / 2) <= reach
    return np.where(known, window, -1).astype(np.int8)


def with_marker(cells, version):
    cells = cells.copy()
    cells[:STRIP, :] = -1
    bits = [1] + [(version >> b) & 1 for b in range(BITS)] + [1]
    for bit, col in zip(bits, BIT_COLUMNS):
        cells[2:5, col - 1 : col + 2] = 100 if bit else 0
    return cells


def read_marker(merged, pose):
    """The version robot's marker shows in a merged map, given its map frame's pose; or None."""
    info = merged.info
    ox, oy = info.origin.position.x, info.origin.position.y
    q = info.origin.orientation
    otheta = 2 * math.atan2(q.z, q.w)
    x, y, theta = pose
    data = merged.data
    bits = []
    for col in BIT_COLUMNS:
        px, py = (col + 0.5) * RESOLUTION, 3.5 * RESOLUTION
        gx = x + math.cos(theta) * px - math.sin(theta) * py - ox
        gy = y + math.sin(theta) * px + math.cos(theta) * py - oy
        lx = math.cos(otheta) * gx + math.sin(otheta) * gy
        ly = -math.sin(otheta) * gx + math.cos(otheta) * gy
        c, r = int(lx // info.resolution), int(ly // info.resolution)
        if not (0 <= c < info.width and 0 <= r < info.height):
            return None
        v = data[r * info.width + c]
        if v < 0:
            return None
        bits.append(1 if v >= 50 else 0)
    if bits[0] != 1 or bits[-1] != 1:
        return None
    return sum(b << i for i, b in enumerate(bits[1:-1]))


def resident_kib(pid):
    status = Path(f"/proc/{pid}/status").read_text()
    fields = dict(line.split(":", 1) for line in status.splitlines() if ":" in line)
    return int(fields["VmRSS"].split()[0]), int(fields["VmHWM"].split()[0])


def cpu_seconds(pid):
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def percentile(values, p):
    if not values:
        return None
    ordered = sorted(values)
    return ordered[min(len(ordered) - 1, int(round(p / 100 * (len(ordered) - 1))))]


def main():
    here = Path(__file__).resolve().parent.parent
    ap = argparse.ArgumentParser()
    ap.add_argument("--mrmap", default=str(here / "target/release/mrmap"))
    ap.add_argument("--robots", type=int, default=2)
    ap.add_argument("--seconds", type=float, default=60)
    ap.add_argument("--domain", type=int, default=201)
    ap.add_argument("--shared", default=str(here.parent / "shared"))
    ap.add_argument("--json")
    args = ap.parse_args()

    world = willow(Path(args.shared))
    robots = windows(world, args.robots)
    names = [f"robot_{k}" for k in range(args.robots)]
    participant = DomainParticipant(args.domain)
    writers = [
        DataWriter(participant, Topic(participant, f"rt/{n}/map", OccupancyGrid), qos=LATCHED)
        for n in names
    ]
    merged_in = DataReader(participant, Topic(participant, "rt/map", OccupancyGrid), qos=LATCHED)
    tf_in = DataReader(participant, Topic(participant, "rt/tf", TFMessage), qos=TF)

    log = tempfile.NamedTemporaryFile("w+", prefix="merge-node-", suffix=".log")
    node = subprocess.Popen(
        [args.mrmap, "merge-node", "--robots", ",".join(names), "--domain", str(args.domain),
         "--duration", str(args.seconds + 8)],
        stderr=log,
    )
    time.sleep(3)  # discovery
    started = time.time()
    published = {n: [] for n in names}  # (version, time its write returned)
    next_due = [started + k / args.robots for k in range(args.robots)]
    version = [0] * args.robots
    frames, joined = {}, {}
    holds = {n: -1 for n in names}
    latencies = {n: [] for n in names}
    merged_maps, memory, next_memory = 0, [], started
    while time.time() < started + args.seconds:
        now = time.time()
        for k, (window, _) in enumerate(robots):
            if now >= next_due[k]:
                share = 0.6 + 0.4 * min(1.0, (now - started) / args.seconds)
                cells = with_marker(revealed(window, share), version[k])
                writers[k].write(grid(f"{names[k]}/map", SIZE, SIZE, RESOLUTION, (0.0, 0.0, 0.0),
                                      cells.ravel().tolist()))
                published[names[k]].append((version[k], time.time()))
                version[k] = (version[k] + 1) % (1 << BITS)
                next_due[k] += 1.0
        for message in tf_in.take(N=100):
            for t in message.transforms:
                name = t.child_frame_id.split("/")[0]
                q = t.transform.rotation
                frames[name] = (t.transform.translation.x, t.transform.translation.y,
                                2 * math.atan2(q.z, q.w))
                joined.setdefault(name, time.time())
        for merged in merged_in.take(N=10):
            got = time.time()
            merged_maps += 1
            merged.data = np.asarray(merged.data, np.int8)
            for name in names:
                shown = read_marker(merged, frames[name]) if name in frames else None
                if shown is None or shown <= holds[name]:
                    continue
                for v, t in published[name]:
                    if holds[name] < v <= shown and name in joined and t >= joined[name]:
                        latencies[name].append(got - t)
                holds[name] = shown
        if now >= next_memory:
            memory.append((round(now - started), resident_kib(node.pid)[0]))
            next_memory += 10
        time.sleep(0.002)
    rss, peak = resident_kib(node.pid)
    cpu = cpu_seconds(node.pid)
    node.wait(timeout=60)
    log.seek(0)
    lines = log.read().splitlines()
    published_maps = sum("published /map" in line for line in lines)
    estimations = [float(line.split(" in ")[1].split()[0]) for line in lines
                   if "pair(s) in" in line]
    every = [x for n in names for x in latencies[n]]
    report = {
        "robots": args.robots,
        "seconds": args.seconds,
        "cells_per_map": SIZE * SIZE,
        "maps_published_by_robots": sum(len(p) for p in published.values()),
        "merged_maps_published": published_maps,
        "merged_maps_received": merged_maps,
        "latency_s": {"median": statistics.median(every) if every else None,
                      "p95": percentile(every, 95), "max": max(every) if every else None,
                      "count": len(every)},
        "joined_after_s": {n: round(joined[n] - started, 2) if n in joined else None
                           for n in names},
        "node_cpu_s": round(cpu, 2),
        "node_cpu_per_merged_map_ms": round(1e3 * cpu / published_maps, 1) if published_maps else None,
        "estimations": len(estimations),
        "estimation_ms": {"median": statistics.median(estimations) if estimations else None,
                          "max": max(estimations) if estimations else None},
        "node_rss_mib": round(rss / 1024, 1),
        "node_peak_rss_mib": round(peak / 1024, 1),
        "rss_mib_every_10_s": [(t, round(k / 1024, 1)) for t, k in memory],
        "node_exit": node.returncode,
    }
    text = json.dumps(report, indent=1)
    print(text)
    if args.json:
        Path(args.json).write_text(text + "\n")


if __name__ == "__main__":
    main()
