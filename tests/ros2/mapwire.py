"""The other side of mrmap's ROS 2 wire tests: Eclipse Cyclone DDS (the DDS that ROS 2 ships as
rmw_cyclonedds_cpp), through its Python binding, with the ROS 2 message types declared here by
their DDS names (nav_msgs::msg::dds_::OccupancyGrid_, ...), as rmw_cyclonedds declares them.

  python mapwire.py merge-check SPEC.json
  python mapwire.py run-check SPEC.json

merge-check: SPEC names the domain, the robots and their maps stage by stage, the seconds between
stages, a robot that floods the node with malformed maps, and how long to listen. Prints one JSON
object: the last /tf frames (child -> [x, y, theta] in the parent), the last /map's size and
cells, and how many /map and /tf messages arrived after the flood ended.

run-check: SPEC names the domain, the robots and how long to listen to a run `mrmap run --ros2`
publishes. Prints per robot the scans (count, beams, stamps in order), odometry count and the
last map's cells, and the /clock and /map counts.

Both also print "graph": the ROS 2 nodes other participants announced on ros_discovery_info (what
`ros2 node list` reads), and per ROS 2 topic another participant publishes, the node whose
announced writers hold that publication's GUID (as DDS discovery reports it), if any.
"""

import json
import math
import sys
import time
from dataclasses import dataclass

from cyclonedds.core import Policy, Qos
from cyclonedds.domain import DomainParticipant
from cyclonedds.idl import IdlStruct
from cyclonedds.idl.types import array, float32, float64, int8, int32, sequence, uint8, uint32
from cyclonedds.pub import DataWriter
from cyclonedds.sub import DataReader
from cyclonedds.topic import Topic
from cyclonedds.util import duration


@dataclass
class Time(IdlStruct, typename="builtin_interfaces::msg::dds_::Time_"):
    sec: int32
    nanosec: uint32


@dataclass
class Header(IdlStruct, typename="std_msgs::msg::dds_::Header_"):
    stamp: Time
    frame_id: str


@dataclass
class Point(IdlStruct, typename="geometry_msgs::msg::dds_::Point_"):
    x: float64
    y: float64
    z: float64


@dataclass
class Vector3(IdlStruct, typename="geometry_msgs::msg::dds_::Vector3_"):
    x: float64
    y: float64
    z: float64


@dataclass
class Quaternion(IdlStruct, typename="geometry_msgs::msg::dds_::Quaternion_"):
    x: float64
    y: float64
    z: float64
    w: float64


@dataclass
class Pose(IdlStruct, typename="geometry_msgs::msg::dds_::Pose_"):
    position: Point
    orientation: Quaternion


@dataclass
class Transform(IdlStruct, typename="geometry_msgs::msg::dds_::Transform_"):
    translation: Vector3
    rotation: Quaternion


@dataclass
class TransformStamped(IdlStruct, typename="geometry_msgs::msg::dds_::TransformStamped_"):
    header: Header
    child_frame_id: str
    transform: Transform


@dataclass
class TFMessage(IdlStruct, typename="tf2_msgs::msg::dds_::TFMessage_"):
    transforms: sequence[TransformStamped]


@dataclass
class MapMetaData(IdlStruct, typename="nav_msgs::msg::dds_::MapMetaData_"):
    map_load_time: Time
    resolution: float32
    width: uint32
    height: uint32
    origin: Pose


@dataclass
class OccupancyGrid(IdlStruct, typename="nav_msgs::msg::dds_::OccupancyGrid_"):
    header: Header
    info: MapMetaData
    data: sequence[int8]


@dataclass
class LaserScan(IdlStruct, typename="sensor_msgs::msg::dds_::LaserScan_"):
    header: Header
    angle_min: float32
    angle_max: float32
    angle_increment: float32
    time_increment: float32
    scan_time: float32
    range_min: float32
    range_max: float32
    ranges: sequence[float32]
    intensities: sequence[float32]


@dataclass
class PoseWithCovariance(IdlStruct, typename="geometry_msgs::msg::dds_::PoseWithCovariance_"):
    pose: Pose
    covariance: array[float64, 36]


@dataclass
class Twist(IdlStruct, typename="geometry_msgs::msg::dds_::Twist_"):
    linear: Vector3
    angular: Vector3


@dataclass
class TwistWithCovariance(IdlStruct, typename="geometry_msgs::msg::dds_::TwistWithCovariance_"):
    twist: Twist
    covariance: array[float64, 36]


@dataclass
class Odometry(IdlStruct, typename="nav_msgs::msg::dds_::Odometry_"):
    header: Header
    child_frame_id: str
    pose: PoseWithCovariance
    twist: TwistWithCovariance


@dataclass
class Clock(IdlStruct, typename="rosgraph_msgs::msg::dds_::Clock_"):
    clock: Time


# rmw_dds_common's graph messages, Iron and later (a GID of 16 bytes: the DDS GUID).
@dataclass
class Gid(IdlStruct, typename="rmw_dds_common::msg::dds_::Gid_"):
    data: array[uint8, 16]


@dataclass
class NodeEntitiesInfo(IdlStruct, typename="rmw_dds_common::msg::dds_::NodeEntitiesInfo_"):
    node_namespace: str
    node_name: str
    reader_gid_seq: sequence[Gid]
    writer_gid_seq: sequence[Gid]


@dataclass
class ParticipantEntitiesInfo(
        IdlStruct, typename="rmw_dds_common::msg::dds_::ParticipantEntitiesInfo_"):
    gid: Gid
    node_entities_info_seq: sequence[NodeEntitiesInfo]


# ROS 2's profiles: maps as map_server offers them, tf reliable and volatile.
LATCHED = Qos(
    Policy.Reliability.Reliable(duration(seconds=1)),
    Policy.Durability.TransientLocal,
    Policy.History.KeepLast(1),
)
TF = Qos(
    Policy.Reliability.Reliable(duration(seconds=1)),
    Policy.Durability.Volatile,
    Policy.History.KeepLast(10),
)
# A listener that misses nothing the writer keeps: scans are offered best effort.
SENSOR = Qos(Policy.Reliability.BestEffort, Policy.History.KeepLast(1000))
STREAM = Qos(
    Policy.Reliability.Reliable(duration(seconds=1)),
    Policy.Durability.Volatile,
    Policy.History.KeepLast(1000),
)


def stamp_now():
    ns = time.time_ns()
    return Time(sec=ns // 10**9, nanosec=ns % 10**9)


def quaternion(theta):
    return Quaternion(x=0.0, y=0.0, z=math.sin(theta / 2), w=math.cos(theta / 2))


def grid(frame, width, height, resolution, origin, data):
    x, y, theta = origin
    return OccupancyGrid(
        header=Header(stamp=stamp_now(), frame_id=frame),
        info=MapMetaData(
            map_load_time=stamp_now(),
            resolution=resolution,
            width=width,
            height=height,
            origin=Pose(position=Point(x=x, y=y, z=0.0), orientation=quaternion(theta)),
        ),
        data=data,
    )


def malformed(k):
    """The wire's bad inputs in turn: cells that do not fill the size, a NaN resolution, an
    empty map, a map of unknown cells only."""
    kind = k % 4
    if kind == 0:
        return grid("bad/map", 20, 20, 0.05, (0, 0, 0), [0] * 399)
    if kind == 1:
        return grid("bad/map", 20, 20, float("nan"), (0, 0, 0), [0] * 400)
    if kind == 2:
        return grid("bad/map", 0, 0, 0.05, (0, 0, 0), [])
    return grid("bad/map", 20, 20, 0.05, (0, 0, 0), [-1] * 400)


def yaw(q):
    return math.atan2(2 * (q.w * q.z + q.x * q.y), 1 - 2 * (q.y * q.y + q.z * q.z))


def merge_check(spec):
    dp = DomainParticipant(spec["domain"])
    writers = {}
    for robot in spec["robots"]:
        topic = Topic(dp, f"rt/{robot['name']}/map", OccupancyGrid, qos=LATCHED)
        writers[robot["name"]] = DataWriter(dp, topic, qos=LATCHED)
    map_reader = DataReader(dp, Topic(dp, "rt/map", OccupancyGrid, qos=LATCHED), qos=LATCHED)
    tf_reader = DataReader(dp, Topic(dp, "rt/tf", TFMessage, qos=TF), qos=TF)
    flood = spec.get("flood")
    flood_writer = None
    if flood:
        flood_topic = Topic(dp, f"rt/{flood['name']}/map", OccupancyGrid, qos=LATCHED)
        flood_writer = DataWriter(dp, flood_topic, qos=LATCHED)

    graph = GraphWatch(dp, {"/map": map_reader, "/tf": tf_reader})
    frames, last_map = {}, None
    counts = {"map": 0, "tf": 0, "map_after_flood": 0, "tf_after_flood": 0}
    flood_done = flood is None

    def listen():
        nonlocal last_map
        graph.poll()
        for m in valid(map_reader.take(100), OccupancyGrid):
            last_map = m
            counts["map"] += 1
            if flood_done:
                counts["map_after_flood"] += 1
        for t in valid(tf_reader.take(100), TFMessage):
            counts["tf"] += 1
            if flood_done:
                counts["tf_after_flood"] += 1
            for f in t.transforms:
                tr = f.transform.translation
                frames[f.child_frame_id] = {
                    "parent": f.header.frame_id,
                    "pose": [tr.x, tr.y, yaw(f.transform.rotation)],
                }

    time.sleep(spec.get("settle_s", 1.0))
    stages = max(len(r["stages"]) for r in spec["robots"])
    for k in range(stages):
        for robot in spec["robots"]:
            if k < len(robot["stages"]):
                s = robot["stages"][k]
                writers[robot["name"]].write(
                    grid(f"{robot['name']}/map", s["width"], s["height"], s["resolution"],
                         s["origin"], s["data"]))
        end = time.time() + spec["stage_interval_s"]
        while time.time() < end:
            listen()
            time.sleep(0.02)
    if flood:
        sent, end = 0, time.time() + flood["seconds"]
        while time.time() < end:
            flood_writer.write(malformed(sent))
            sent += 1
            listen()
            time.sleep(1.0 / flood["hz"])
        counts["flood_sent"] = sent
        flood_done = True
    end = time.time() + spec["listen_s"]
    while time.time() < end:
        listen()
        time.sleep(0.02)
    result = {"frames": frames, "counts": counts, "graph": graph.report()}
    if last_map is not None:
        result["map"] = {
            "frame": last_map.header.frame_id,
            "width": last_map.info.width,
            "height": last_map.info.height,
            "resolution": last_map.info.resolution,
            "occupied": sum(1 for v in last_map.data if v > 50),
            "known": sum(1 for v in last_map.data if v >= 0),
        }
    print(json.dumps(result))


class GraphWatch:
    """What `ros2 node list` would learn: the announcements on ros_discovery_info; and, to tie a
    ROS 2 topic's writer to a node, the GUIDs of the publications our readers matched, as DDS
    discovery reports them."""

    def __init__(self, dp, readers):
        self.dp = dp
        topic = Topic(dp, "ros_discovery_info", ParticipantEntitiesInfo, qos=LATCHED)
        self.announcements = DataReader(dp, topic, qos=LATCHED)
        self.readers = readers
        self.last = {}
        self.writers = {}
        self.next_match = 0.0

    def poll(self, now=False):
        for a in valid(self.announcements.take(100), ParticipantEntitiesInfo):
            self.last[bytes(a.gid.data)] = a
        # The writers while they live (a run's are gone when it ends), twice a second.
        if now or time.time() >= self.next_match:
            self.next_match = time.time() + 0.5
            for topic, reader in self.readers.items():
                for handle in reader.get_matched_publications():
                    e = reader.get_matched_publication_data(handle)
                    if e is not None and e.participant_key != self.dp.guid:
                        self.writers[e.key.bytes] = topic

    def report(self):
        self.poll(now=True)
        nodes, topics = [], {}
        for a in self.last.values():
            for n in a.node_entities_info_seq:
                name = f"{n.node_namespace.rstrip('/')}/{n.node_name}"
                nodes.append(name)
                for g in n.writer_gid_seq:
                    topic = self.writers.get(bytes(g.data))
                    if topic is not None:
                        topics[topic] = name
        unlisted = sorted(set(self.writers.values()) - set(topics))
        return {"nodes": sorted(nodes), "topic_nodes": topics, "unlisted_topics": unlisted}


def valid(samples, kind):
    """The samples that carry data: a writer that goes away leaves a sample without any."""
    return [m for m in samples if isinstance(m, kind)]


def nanos(t):
    return t.sec * 10**9 + t.nanosec


def run_check(spec):
    dp = DomainParticipant(spec["domain"])
    robots = {}
    for name in spec["robots"]:
        robots[name] = {
            "scan": DataReader(dp, Topic(dp, f"rt/{name}/scan", LaserScan, qos=SENSOR), qos=SENSOR),
            "odom": DataReader(dp, Topic(dp, f"rt/{name}/odom", Odometry, qos=STREAM), qos=STREAM),
            "map": DataReader(dp, Topic(dp, f"rt/{name}/map", OccupancyGrid, qos=LATCHED), qos=LATCHED),
        }
    clock = DataReader(dp, Topic(dp, "rt/clock", Clock, qos=STREAM), qos=STREAM)
    global_map = DataReader(dp, Topic(dp, "rt/map", OccupancyGrid, qos=LATCHED), qos=LATCHED)
    seen = {
        name: {"scans": 0, "beams": set(), "scan_stamps_ordered": True, "last_scan_ns": -1,
               "odom": 0, "maps": 0, "last_map": None}
        for name in robots
    }
    clocks, clock_ordered, last_clock, maps = 0, True, -1, 0
    graph = GraphWatch(dp, {"/clock": clock, "/map": global_map, **{
        f"/{name}/{kind}": r[kind] for name, r in robots.items() for kind in r}})
    end = time.time() + spec["listen_s"]
    while time.time() < end:
        graph.poll()
        for name, r in robots.items():
            s = seen[name]
            for m in valid(r["scan"].take(1000), LaserScan):
                s["scans"] += 1
                s["beams"].add(len(m.ranges))
                ns = nanos(m.header.stamp)
                s["scan_stamps_ordered"] &= ns > s["last_scan_ns"]
                s["last_scan_ns"] = ns
            s["odom"] += len(valid(r["odom"].take(1000), Odometry))
            for m in valid(r["map"].take(10), OccupancyGrid):
                s["maps"] += 1
                s["last_map"] = m
        for c in valid(clock.take(1000), Clock):
            clocks += 1
            clock_ordered &= nanos(c.clock) >= last_clock
            last_clock = nanos(c.clock)
        maps += len(valid(global_map.take(10), OccupancyGrid))
        time.sleep(0.01)
    out = {"clock": clocks, "clock_ordered": clock_ordered, "global_maps": maps, "robots": {},
           "graph": graph.report()}
    for name, s in seen.items():
        m = s["last_map"]
        out["robots"][name] = {
            "scans": s["scans"],
            "beams": sorted(s["beams"]),
            "scan_stamps_ordered": s["scan_stamps_ordered"],
            "odom": s["odom"],
            "maps": s["maps"],
            "last_map": None if m is None else {
                "frame": m.header.frame_id,
                "width": m.info.width,
                "height": m.info.height,
                "resolution": m.info.resolution,
                "origin": [m.info.origin.position.x, m.info.origin.position.y],
                "data": list(m.data),
            },
        }
    print(json.dumps(out))


def main():
    command, path = sys.argv[1], sys.argv[2]
    with open(path) as f:
        spec = json.load(f)
    if command == "merge-check":
        merge_check(spec)
    elif command == "run-check":
        run_check(spec)
    else:
        sys.exit(f"unknown command {command}")


if __name__ == "__main__":
    main()
