"""The other side of mrmap's bag tests: rosbags (an independent pure-Python rosbag2 reader and
writer) writes bags from CARMEN logs and checks the bags mrmap writes.

    bagtool.py from-carmen LOG OUT --storage mcap|sqlite3 [--zstd] [--tf] [--break WHAT]
    bagtool.py check BAG RUN_DIR

`check` decodes every message twice: with the types rosbags ships for ROS 2 Humble, and with
the types parsed from the bag's own schemas (so a wrong `ros2msg` definition fails too). It prints
one JSON line of what it found and exits 1 on the first disagreement.
"""

import argparse
import gzip
import json
import math
import sys
from pathlib import Path

from rosbags.rosbag2 import Reader, Writer
from rosbags.rosbag2.enums import CompressionFormat, CompressionMode, StoragePlugin
from rosbags.typesys import Stores, get_typestore, get_types_from_msg

HUMBLE = get_typestore(Stores.ROS2_HUMBLE)


def carmen_scans(path):
    """(time, (x, y, theta) of the laser, first bearing, increment, max range, ranges)."""
    opener = gzip.open if Path(path).read_bytes()[:2] == b"\x1f\x8b" else open
    with opener(path, "rt") as f:
        for line in f:
            fields = line.split()
            if not fields:
                continue
            if fields[0] == "FLASER":
                n = int(fields[1])
                ranges = [float(v) for v in fields[2 : 2 + n]]
                p = 2 + n
                pose = tuple(float(v) for v in fields[p : p + 3])
                yield float(fields[p + 6]), pose, -math.pi / 2, math.pi / n, 81.8, ranges
            elif fields[0] == "ROBOTLASER1":
                start, res, max_range = float(fields[2]), float(fields[4]), float(fields[5])
                n = int(fields[8])
                ranges = [float(v) for v in fields[9 : 9 + n]]
                m = int(fields[9 + n])
                p = 10 + n + m
                pose = tuple(float(v) for v in fields[p : p + 3])
                yield float(fields[p + 11]), pose, start, res, max_range, ranges


def stamp(t):
    ns = round(t * 1e9)
    return HUMBLE.types["builtin_interfaces/msg/Time"](sec=ns // 10**9, nanosec=ns % 10**9), ns


def quaternion(theta):
    q = HUMBLE.types["geometry_msgs/msg/Quaternion"]
    return q(x=0.0, y=0.0, z=math.sin(theta / 2), w=math.cos(theta / 2))


def from_carmen(args):
    import numpy as np

    t = HUMBLE.types
    header = t["std_msgs/msg/Header"]
    writer = Writer(
        Path(args.out),
        version=8,
        storage_plugin=StoragePlugin.MCAP if args.storage == "mcap" else StoragePlugin.SQLITE3,
    )
    if args.zstd:
        writer.set_compression(CompressionMode.STORAGE, CompressionFormat.ZSTD)
    with writer:
        if args.broken != "no-scans":
            scans = writer.add_connection("/scan", "sensor_msgs/msg/LaserScan", typestore=HUMBLE)
        if args.tf:
            odom = writer.add_connection("/tf", "tf2_msgs/msg/TFMessage", typestore=HUMBLE)
        else:
            odom = writer.add_connection("/odom", "nav_msgs/msg/Odometry", typestore=HUMBLE)
        static = writer.add_connection("/tf_static", "tf2_msgs/msg/TFMessage", typestore=HUMBLE)
        first = None
        last_ns = 0
        for k, (time, (x, y, theta), bearing, increment, max_range, ranges) in enumerate(
            carmen_scans(args.log)
        ):
            stamp_msg, ns = stamp(time)
            # Log times never go back, as a recorder's receive times do; the stamps keep the log's.
            last_ns = max(last_ns, ns)
            if first is None:
                first = ns
                mount = t["geometry_msgs/msg/TransformStamped"](
                    header=header(stamp=stamp_msg, frame_id="base_link"),
                    child_frame_id="laser",
                    transform=t["geometry_msgs/msg/Transform"](
                        translation=t["geometry_msgs/msg/Vector3"](x=0.0, y=0.0, z=0.0),
                        rotation=quaternion(0.0),
                    ),
                )
                writer.write(
                    static,
                    ns,
                    HUMBLE.serialize_cdr(t["tf2_msgs/msg/TFMessage"](transforms=[mount]), "tf2_msgs/msg/TFMessage"),
                )
            n = len(ranges)
            if args.broken == "ranges-count" and k == 5:
                ranges = ranges[:-10]
            scan = t["sensor_msgs/msg/LaserScan"](
                header=header(stamp=stamp_msg, frame_id="laser"),
                angle_min=bearing,
                angle_max=bearing + (n - 1) * increment,
                angle_increment=increment,
                time_increment=0.0,
                scan_time=0.0,
                range_min=0.0,
                range_max=max_range,
                ranges=np.array(ranges, dtype=np.float32),
                intensities=np.array([], dtype=np.float32),
            )
            data = HUMBLE.serialize_cdr(scan, "sensor_msgs/msg/LaserScan")
            if args.broken == "short-cdr" and k == 3:
                data = data[: len(data) // 2]
            if args.broken != "no-scans":
                writer.write(scans, last_ns, data)
            pose = t["geometry_msgs/msg/Pose"](
                position=t["geometry_msgs/msg/Point"](x=x, y=y, z=0.0), orientation=quaternion(theta)
            )
            odometry = t["nav_msgs/msg/Odometry"](
                header=header(stamp=stamp_msg, frame_id="odom"),
                child_frame_id="base_link",
                pose=t["geometry_msgs/msg/PoseWithCovariance"](pose=pose, covariance=np.zeros(36)),
                twist=t["geometry_msgs/msg/TwistWithCovariance"](
                    twist=t["geometry_msgs/msg/Twist"](
                        linear=t["geometry_msgs/msg/Vector3"](x=0.0, y=0.0, z=0.0),
                        angular=t["geometry_msgs/msg/Vector3"](x=0.0, y=0.0, z=0.0),
                    ),
                    covariance=np.zeros(36),
                ),
            )
            if args.tf:
                moved = t["geometry_msgs/msg/TransformStamped"](
                    header=header(stamp=stamp_msg, frame_id="odom"),
                    child_frame_id="base_link",
                    transform=t["geometry_msgs/msg/Transform"](
                        translation=t["geometry_msgs/msg/Vector3"](x=x, y=y, z=0.0),
                        rotation=quaternion(theta),
                    ),
                )
                message = t["tf2_msgs/msg/TFMessage"](transforms=[moved])
                writer.write(odom, last_ns, HUMBLE.serialize_cdr(message, "tf2_msgs/msg/TFMessage"))
            else:
                writer.write(odom, last_ns, HUMBLE.serialize_cdr(odometry, "nav_msgs/msg/Odometry"))
    print(json.dumps({"written": args.out}))


def read_map_yaml(path):
    """A map_server map as (resolution, origin, width, height, cells row 0 at the bottom)."""
    meta = {}
    for line in Path(path).read_text().splitlines():
        if ":" in line:
            k, v = line.split(":", 1)
            meta[k.strip()] = v.strip()
    image = Path(path).parent / meta["image"]
    data = image.read_bytes()
    # P5: magic, width, height, maxval, one whitespace byte, then the pixels.
    tokens, at = [], 0
    while len(tokens) < 4:
        while data[at : at + 1].isspace():
            at += 1
        if data[at : at + 1] == b"#":
            while data[at : at + 1] != b"\n":
                at += 1
            continue
        start = at
        while not data[at : at + 1].isspace():
            at += 1
        tokens.append(data[start:at])
    width, height = int(tokens[1]), int(tokens[2])
    pixels = data[at + 1 : at + 1 + width * height]
    cells = []
    for row in range(height - 1, -1, -1):
        for col in range(width):
            p = pixels[row * width + col]
            cells.append(100 if p == 0 else 0 if p == 254 else -1)
    origin = [float(v) for v in meta["origin"].strip("[]").split(",")]
    return float(meta["resolution"]), origin, width, height, cells


def own_typestore(reader):
    """Types parsed from the bag's schemas alone."""
    store = get_typestore(Stores.EMPTY)
    types = {}
    for c in reader.connections:
        text = c.msgdef.data
        types.update(get_types_from_msg(text.split("=" * 80)[0], c.msgtype))
        for part in text.split("=" * 80 + "\n")[1:]:
            head, body = part.split("\n", 1)
            name = head.removeprefix("MSG: ")
            pkg, leaf = name.split("/")
            types.update(get_types_from_msg(body, f"{pkg}/msg/{leaf}"))
    store.register(types)
    return store


def fail(what):
    print(json.dumps({"error": what}))
    sys.exit(1)


def check(args):
    run = Path(args.run)
    report = json.loads((run / "report.json").read_text())
    names = [r["name"] for r in report["robots"]]
    counts, last_stamp, last_maps = {}, {}, {}
    with Reader(Path(args.bag)) as reader:
        own = own_typestore(reader)
        for conn, log_ns, raw in reader.messages():
            a = HUMBLE.deserialize_cdr(raw, conn.msgtype)
            b = own.deserialize_cdr(raw, conn.msgtype)
            if repr(a) != repr(b).replace(type(b).__module__, type(a).__module__):
                fail(f"{conn.topic}: the bag's schema decodes differently from Humble's type")
            counts[conn.topic] = counts.get(conn.topic, 0) + 1
            header = getattr(a, "header", None)
            if header is not None:
                ns = header.stamp.sec * 10**9 + header.stamp.nanosec
                if ns != log_ns:
                    fail(f"{conn.topic}: header stamp {ns} but log time {log_ns}")
            if log_ns < last_stamp.get(conn.topic, 0):
                fail(f"{conn.topic}: time goes back at {log_ns}")
            last_stamp[conn.topic] = log_ns
            if conn.msgtype == "nav_msgs/msg/OccupancyGrid":
                last_maps[conn.topic] = a
            if conn.msgtype == "sensor_msgs/msg/LaserScan":
                n = round((a.angle_max - a.angle_min) / a.angle_increment) + 1
                if n != len(a.ranges):
                    fail(f"{conn.topic}: {len(a.ranges)} ranges for {n} beams")
    for i, name in enumerate(names):
        want = report["robots"][i]["scans"]
        for leaf in ["scan", "odom", "ground_truth"]:
            got = counts.get(f"/{name}/{leaf}", 0)
            if got != want:
                fail(f"/{name}/{leaf}: {got} messages, the run took {want} scans")
        grid = last_maps.get(f"/{name}/map")
        if grid is None:
            fail(f"/{name}/map: no map")
        res, origin, w, h, cells = read_map_yaml(run / "robots" / name / "map.yaml")
        if (grid.info.width, grid.info.height) != (w, h):
            fail(f"/{name}/map: {grid.info.width} x {grid.info.height}, map.yaml {w} x {h}")
        if abs(grid.info.resolution - res) > 1e-6:
            fail(f"/{name}/map: resolution {grid.info.resolution}, map.yaml {res}")
        if abs(grid.info.origin.position.x - origin[0]) > 1e-3 or abs(grid.info.origin.position.y - origin[1]) > 1e-3:
            fail(f"/{name}/map: origin differs from map.yaml's")
        differ = sum(1 for u, v in zip(grid.data.tolist(), cells) if u != v)
        if differ:
            fail(f"/{name}/map: {differ} cells differ from map.yaml")
    for topic in ["/map", "/clock", "/tf", "/tf_static"]:
        if not counts.get(topic):
            fail(f"{topic}: no messages")
    print(json.dumps({"topics": counts}))


def main():
    parser = argparse.ArgumentParser()
    sub = parser.add_subparsers(dest="command", required=True)
    p = sub.add_parser("from-carmen")
    p.add_argument("log")
    p.add_argument("out")
    p.add_argument("--storage", choices=["mcap", "sqlite3"], default="mcap")
    p.add_argument("--zstd", action="store_true")
    p.add_argument("--tf", action="store_true", help="odometry as /tf (odom -> base_link), not /odom")
    p.add_argument("--break", dest="broken", choices=["no-scans", "ranges-count", "short-cdr"])
    p = sub.add_parser("check")
    p.add_argument("bag")
    p.add_argument("run")
    args = parser.parse_args()
    {"from-carmen": from_carmen, "check": check}[args.command](args)


if __name__ == "__main__":
    main()
