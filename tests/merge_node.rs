//! `mrmap merge-node` on the wire, against an independent implementation on the other side:
//! Eclipse Cyclone DDS (the DDS ROS 2 ships as rmw_cyclonedds_cpp), through its Python binding
//! (`tests/ros2/mapwire.py`), publishes robots' partial maps as ROS 2 OccupancyGrids and reads
//! what the node publishes. `.ci/run` puts `cyclonedds` in `target/test-venv`; elsewhere set
//! `MRMAP_TEST_PYTHON`. Without one these tests say so and pass, except under CI (`CI` set).
//! Needs the `ros2` feature.
#![cfg(feature = "ros2")]

mod testenv;

use mrmap::merge::evaluation::{Source, cut_view, overlapping_case};
use mrmap::pose::{Pose2, angle_distance, xy_theta};
use mrmap::ros2::OccupancyGridMsg;
use mrmap::{grid::CellState, grid::OccupancyGrid};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use serde_json::{Value, json};
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

fn python() -> Option<PathBuf> {
    testenv::test_python("cyclonedds.domain")
}

/// `map` with only the cells within `share` of its half-diagonal from its centre known: what a
/// robot has explored of it so far.
fn explored(map: &OccupancyGrid, share: f64) -> OccupancyGrid {
    let g = map.geometry();
    let (w, h) = (g.width() as f64, g.height() as f64);
    let reach = share * 0.5 * w.hypot(h);
    let states: Vec<CellState> = (0..g.len())
        .map(|i| {
            let (c, r) = ((i % g.width()) as f64, (i / g.width()) as f64);
            if (c - w / 2.0).hypot(r - h / 2.0) <= reach {
                map.state(i)
            } else {
                CellState::Unknown
            }
        })
        .collect();
    OccupancyGrid::from_states(*g, &states)
}

fn stage(map: &OccupancyGrid) -> Value {
    let m = OccupancyGridMsg::of_map(map, 0, "");
    let (x, y, theta) = xy_theta(map.geometry().origin());
    json!({
        "width": m.width,
        "height": m.height,
        "resolution": map.geometry().resolution(),
        "origin": [x, y, theta],
        "data": m.data,
    })
}

fn source(name: &str, world: mrmap::world::World) -> Source {
    let map = mrmap::merge::evaluation::visible_walls(&world.to_map().to_occupancy());
    let (w, h) = map.geometry().extent();
    Source {
        name: name.into(),
        map,
        view_resolution: 0.04,
        view_size: ((0.5 * w).clamp(5.0, 8.0), (0.5 * h).clamp(4.0, 8.0)),
    }
}

/// Runs `cmd` to its end or until `limit`, then kills it; its output either way.
fn output_within(mut cmd: Command, limit: Duration) -> (Option<i32>, String, String) {
    let mut child = cmd
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("start");
    // Drained as they fill: a listener's report is megabytes, more than a pipe holds.
    let drain = |pipe: Option<Box<dyn std::io::Read + Send>>| {
        std::thread::spawn(move || {
            let mut text = String::new();
            if let Some(mut pipe) = pipe {
                pipe.read_to_string(&mut text).ok();
            }
            text
        })
    };
    let stdout = drain(child.stdout.take().map(|p| Box::new(p) as _));
    let stderr = drain(child.stderr.take().map(|p| Box::new(p) as _));
    let started = Instant::now();
    let code = loop {
        if let Some(status) = child.try_wait().unwrap() {
            break status.code();
        }
        if started.elapsed() > limit {
            child.kill().ok();
            child.wait().ok();
            break None;
        }
        std::thread::sleep(Duration::from_millis(50));
    };
    (code, stdout.join().unwrap(), stderr.join().unwrap())
}

#[test]
fn the_node_merges_maps_cyclone_dds_publishes_and_drops_what_is_not_a_map() {
    let Some(python) = python() else { return };
    let mut rng = ChaCha8Rng::seed_from_u64(11);
    let classroom = source("classroom", mrmap::world::designs::classroom());
    let case = overlapping_case(&classroom, (0.6, 0.9), 1.0, &mut rng).expect("a pair of views");
    let truth = case.truth.expect("overlapping views have an answer");
    let elsewhere = source("two_rooms", mrmap::world::designs::two_rooms());
    let unrelated = cut_view(
        &elsewhere.map,
        &Pose2::identity(),
        elsewhere.view_size,
        0.04,
        &mut rng,
    );
    // Each robot's map grows over three publications, as exploring robots' maps do; a pair is
    // used once two estimates of changed maps agree.
    let growing = |m: &OccupancyGrid| -> Vec<Value> {
        [0.7, 0.85, 1.0]
            .iter()
            .map(|&s| stage(&explored(m, s)))
            .collect()
    };
    let domain = 40 + std::process::id() % 150;
    let spec = json!({
        "domain": domain,
        "settle_s": 2.0,
        "stage_interval_s": 3.0,
        "listen_s": 3.0,
        "robots": [
            {"name": "robot_0", "stages": growing(&case.a)},
            {"name": "robot_1", "stages": growing(&case.b)},
            {"name": "robot_2", "stages": growing(&unrelated)},
        ],
        "flood": {"name": "robot_bad", "hz": 100.0, "seconds": 3.0},
    });
    let dir = tempfile::tempdir().unwrap();
    let spec_path = dir.path().join("spec.json");
    std::fs::write(&spec_path, spec.to_string()).unwrap();

    let mut node = Command::new(env!("CARGO_BIN_EXE_mrmap"));
    node.args([
        "merge-node",
        "--robots",
        "robot_0,robot_1,robot_2,robot_bad",
        "--rate",
        "4",
        "--estimation-rate",
        "2",
        "--duration",
        "22",
        "--domain",
        &domain.to_string(),
    ]);
    let node = std::thread::spawn(move || output_within(node, Duration::from_secs(40)));
    let mut other_side = Command::new(&python);
    other_side
        .arg(Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/ros2/mapwire.py"))
        .arg("merge-check")
        .arg(&spec_path);
    let (code, stdout, stderr) = output_within(other_side, Duration::from_secs(40));
    assert_eq!(code, Some(0), "mapwire.py: {stderr}");
    let (node_code, _, node_log) = node.join().unwrap();
    assert_eq!(node_code, Some(0), "the node: {node_log}");
    eprintln!("{node_log}");
    let seen: Value = serde_json::from_str(stdout.trim()).unwrap();

    let frames = &seen["frames"];
    let pose_of = |frame: &str| -> Option<(f64, f64, f64)> {
        let f = &frames[frame];
        (f["parent"] == "map").then(|| {
            let p = f["pose"].as_array().unwrap();
            (
                p[0].as_f64().unwrap(),
                p[1].as_f64().unwrap(),
                p[2].as_f64().unwrap(),
            )
        })
    };
    let origin =
        pose_of("robot_0/map").unwrap_or_else(|| panic!("no robot_0/map in {frames}\n{node_log}"));
    assert!(origin.0.hypot(origin.1) < 1e-9 && origin.2.abs() < 1e-9);
    let (x, y, theta) =
        pose_of("robot_1/map").unwrap_or_else(|| panic!("no robot_1/map in {frames}\n{node_log}"));
    let (tx, ty, tt) = xy_theta(&truth);
    let (dxy, dth) = ((x - tx).hypot(y - ty), angle_distance(theta, tt));
    assert!(
        dxy <= 3.0 * 0.04 && dth <= 1f64.to_radians(),
        "robot_1's map placed {dxy:.3} m and {:.2}° off the truth\n{node_log}",
        dth.to_degrees()
    );
    for absent in ["robot_2/map", "robot_bad/map"] {
        assert!(frames[absent].is_null(), "{absent} was fused: {frames}");
    }
    let map = &seen["map"];
    assert_eq!(map["frame"], "map");
    assert!(map["occupied"].as_u64().unwrap() > 500, "{map}");
    // The flood did not stop the node: it still published afterwards.
    let counts = &seen["counts"];
    assert!(counts["flood_sent"].as_u64().unwrap() > 100, "{counts}");
    assert!(
        counts["tf_after_flood"].as_u64().unwrap() > 0,
        "{counts}\n{node_log}"
    );
    assert!(node_log.contains("robot_bad: dropped"), "{node_log}");
    // The ROS 2 graph knows the node, and that it is the one publishing /map and /tf: the
    // announcement `ros2 node list` reads holds the writers DDS discovery reports.
    let graph = &seen["graph"];
    assert_eq!(graph["nodes"], json!(["/mrmap_merge_node"]), "{graph}");
    for topic in ["/map", "/tf"] {
        assert_eq!(graph["topic_nodes"][topic], "/mrmap_merge_node", "{graph}");
    }
    assert_eq!(graph["unlisted_topics"], json!([]), "{graph}");
    assert!(node_log.contains("robot_0 + robot_1: valid"), "{node_log}");
    // Every malformed map was counted and dropped, none taken.
    let summary = node_log
        .lines()
        .find(|l| l.contains("robot_bad:") && l.contains("received"))
        .unwrap_or_else(|| panic!("no summary of robot_bad: {node_log}"));
    let numbers: Vec<u64> = summary
        .split(|c: char| !c.is_ascii_digit())
        .filter_map(|t| t.parse().ok())
        .collect();
    assert!(
        numbers.len() == 2 && numbers[0] == numbers[1] && numbers[0] > 100,
        "{summary}"
    );
}

#[test]
fn ros_names_become_dds_names_and_back() {
    use mrmap::ros2::wire::{dds_topic, dds_type, ros_topic};
    assert_eq!(dds_topic("/robot_0/map"), "rt/robot_0/map");
    assert_eq!(ros_topic("rt/robot_0/map").as_deref(), Some("/robot_0/map"));
    assert_eq!(ros_topic("DCPSParticipant"), None);
    assert_eq!(
        dds_type("nav_msgs/msg/OccupancyGrid"),
        "nav_msgs::msg::dds_::OccupancyGrid_"
    );
    assert_eq!(
        dds_type("tf2_msgs/msg/TFMessage"),
        "tf2_msgs::msg::dds_::TFMessage_"
    );
    use mrmap::ros2::merge_node::robot_of_topic;
    assert_eq!(robot_of_topic("/robot_0/map").as_deref(), Some("robot_0"));
    assert_eq!(robot_of_topic("/fleet/r1/map").as_deref(), Some("fleet/r1"));
    assert_eq!(robot_of_topic("/map"), None);
    assert_eq!(robot_of_topic("/robot_0/scan"), None);
}

#[test]
fn the_raw_adapter_restores_the_header_the_payload_came_without() {
    use mrmap::ros2::wire::{RawCdr, RawCdrAdapter, RawCdrDecoder};
    use mrmap::ros2::{Clock, RosMessage, Time};
    use rustdds::no_key::{Decode, SerializerAdapter};
    let clock = Clock {
        clock: Time {
            sec: 12,
            nanosec: 34,
        },
    };
    let cdr = clock.to_cdr();
    let payload = RawCdrAdapter::to_bytes(&RawCdr::new(cdr.clone())).unwrap();
    assert_eq!(&payload[..], &cdr[4..]);
    let back = RawCdrDecoder
        .decode_bytes(&payload, RawCdrAdapter::output_encoding())
        .unwrap();
    assert_eq!(Clock::from_cdr(back.bytes()).unwrap(), clock);
}

/// A 6 × 5 m room at 0.05 m with walls inside, its frame at `at`.
fn room(at: Pose2) -> OccupancyGrid {
    let g = mrmap::grid::GridGeometry::new(0.05, at, 120, 100).unwrap();
    let states: Vec<CellState> = (0..g.len())
        .map(|i| {
            let (c, r) = (i % 120, i / 120);
            let wall = c == 5
                || r == 5
                || c == 114
                || r == 94
                || (c == 60 && r < 50)
                || (r == 70 && c > 80);
            if wall {
                CellState::Occupied
            } else if c > 5 && r > 5 && c < 114 && r < 94 {
                CellState::Free
            } else {
                CellState::Unknown
            }
        })
        .collect();
    OccupancyGrid::from_states(g, &states)
}

#[test]
fn maps_that_are_not_maps_are_dropped_and_the_last_good_one_kept() {
    use mrmap::ros2::merge_node::{Estimator, MergeCore, NodeOptions};
    let mut estimator = Estimator::new(&NodeOptions::default());
    let mut core = MergeCore::new(NodeOptions::default());
    let a = core.robot("a");
    let good = OccupancyGridMsg::of_map(&room(Pose2::identity()), 1, "a/map");
    core.receive(a, good.clone()).unwrap();
    let mut short = good.clone();
    short.data.pop();
    let mut nan = good.clone();
    nan.resolution = f32::NAN;
    let mut unknown = good.clone();
    unknown.data.iter_mut().for_each(|v| *v = -1);
    let mut walls_gone = good.clone();
    walls_gone.data.iter_mut().for_each(|v| *v = (*v).min(0));
    let mut huge = good.clone();
    huge.width = 100_000;
    huge.height = 100_000;
    let cases = [
        (short, "11999 cells for a 120 × 100 map"),
        (nan, "make no grid"),
        (unknown, "every cell is unknown"),
        (walls_gone, "no occupied cell"),
        (
            OccupancyGridMsg::default(),
            "resolution 0 and size 0 × 0 make no grid",
        ),
        (huge, "--max-cells"),
    ];
    let n = cases.len();
    for (message, why) in cases {
        let err = core.receive(a, message).unwrap_err();
        assert!(err.contains(why), "`{why}` not in: {err}");
    }
    assert_eq!(core.counts(a), (1 + n, n));
    core.estimate(&mut estimator);
    let merged = core.fuse().expect("the good map stands");
    assert_eq!(merged.map.geometry().width(), 120);
    assert_eq!(
        merged.frames,
        vec![("a/map".to_string(), Pose2::identity())]
    );
}

#[test]
fn known_initial_poses_place_the_maps_without_estimating() {
    use mrmap::ros2::merge_node::{Estimator, MergeCore, NodeOptions, check_options};
    let b_at = mrmap::pose::pose(0.4, -0.2, 0.3);
    let options = NodeOptions {
        robots: Some(vec!["a".into(), "b".into()]),
        initial_poses: [
            ("a".to_string(), Pose2::identity()),
            ("b".to_string(), b_at),
        ]
        .into_iter()
        .collect(),
        ..NodeOptions::default()
    };
    check_options(&options).unwrap();
    let mut estimator = Estimator::new(&options);
    let mut core = MergeCore::new(options);
    let (a, b) = (core.robot("a"), core.robot("b"));
    // The same room in both: without known poses the engine would find them identical.
    let map = room(Pose2::identity());
    core.receive(a, OccupancyGridMsg::of_map(&map, 1, "a/map"))
        .unwrap();
    core.receive(b, OccupancyGridMsg::of_map(&map, 1, "b/map"))
        .unwrap();
    assert!(
        core.estimate(&mut estimator).is_empty(),
        "nothing is estimated"
    );
    let merged = core.fuse().unwrap();
    assert_eq!(merged.frames.len(), 2);
    assert_eq!(merged.frames[1], ("b/map".to_string(), b_at));
}

#[test]
fn options_that_cannot_work_are_refused_by_flag() {
    use mrmap::ros2::merge_node::{NodeOptions, check_options};
    let cases = [
        (
            NodeOptions {
                merging_rate: 0.0,
                ..NodeOptions::default()
            },
            "--rate",
        ),
        (
            NodeOptions {
                estimation_rate: f64::NAN,
                ..NodeOptions::default()
            },
            "--estimation-rate",
        ),
        (
            NodeOptions {
                domain: 300,
                ..NodeOptions::default()
            },
            "--domain",
        ),
        (
            NodeOptions {
                robots: Some(vec!["a".into(), "b".into()]),
                initial_poses: [("a".to_string(), Pose2::identity())].into_iter().collect(),
                ..NodeOptions::default()
            },
            "robot `b` has none",
        ),
    ];
    for (options, expected) in cases {
        let err = check_options(&options).unwrap_err().to_string();
        assert!(err.contains(expected), "{err}");
    }
}

#[test]
fn a_run_published_live_reaches_cyclone_dds_as_the_run_records_it() {
    let Some(python) = python() else { return };
    let dir = tempfile::tempdir().unwrap();
    let domain = 40 + (std::process::id() + 75) % 150;
    let spec_path = dir.path().join("spec.json");
    let spec = json!({"domain": domain, "robots": ["robot_0", "robot_1"], "listen_s": 14.0});
    std::fs::write(&spec_path, spec.to_string()).unwrap();
    let mut listener = Command::new(&python);
    listener
        .arg(Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/ros2/mapwire.py"))
        .arg("run-check")
        .arg(&spec_path);
    let listener = std::thread::spawn(move || output_within(listener, Duration::from_secs(40)));
    // Discovery first: scans are best effort, and the first would go to nobody.
    std::thread::sleep(Duration::from_secs(3));
    let out = dir.path().join("run");
    let run = Command::new(env!("CARGO_BIN_EXE_mrmap"))
        .args(["run", "arena1-two", "--duration", "10", "--quiet", "--ros2"])
        .args(["--domain", &domain.to_string(), "--pace", "2", "--out"])
        .arg(&out)
        .output()
        .unwrap();
    assert!(
        run.status.success(),
        "{}",
        String::from_utf8_lossy(&run.stderr)
    );
    let (code, stdout, stderr) = listener.join().unwrap();
    assert_eq!(code, Some(0), "mapwire.py: {stderr}");
    let seen: Value = serde_json::from_str(stdout.trim()).unwrap();
    let report: Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("report.json")).unwrap()).unwrap();
    // Reliable, and the subscriber matched before the first step: one /clock per step, all of them.
    assert_eq!(
        seen["clock"], report["steps"],
        "/clock messages against the run's steps"
    );
    assert_eq!(seen["clock_ordered"], true);
    assert!(seen["global_maps"].as_u64().unwrap() >= 1);
    // One ROS 2 node publishes the whole run, every one of its topics announced as its own.
    let graph = &seen["graph"];
    assert_eq!(graph["nodes"], json!(["/mrmap_sim"]), "{graph}");
    for topic in ["/clock", "/robot_0/scan", "/robot_1/odom", "/robot_0/map"] {
        assert_eq!(graph["topic_nodes"][topic], "/mrmap_sim", "{graph}");
    }
    assert_eq!(graph["unlisted_topics"], json!([]), "{graph}");
    for (k, name) in ["robot_0", "robot_1"].iter().enumerate() {
        let got = &seen["robots"][name];
        let scans = report["robots"][k]["scans"].as_u64().unwrap();
        let received = got["scans"].as_u64().unwrap();
        // Best effort on one machine: all of them, or all but a handful.
        assert!(
            received + 5 >= scans && received <= scans,
            "{name}: {received} of {scans} scans"
        );
        assert_eq!(got["scan_stamps_ordered"], true);
        assert_eq!(
            got["odom"].as_u64().unwrap(),
            scans,
            "{name}: odometry per scan"
        );
        assert_eq!(
            got["beams"].as_array().unwrap().len(),
            1,
            "{name}: {}",
            got["beams"]
        );
        // The last map on the wire is the map the run saved, cell for cell.
        let saved =
            mrmap::grid::MapServerMap::load(&out.join(format!("robots/{name}/map.yaml"))).unwrap();
        let last = &got["last_map"];
        assert_eq!(last["frame"], format!("{name}/map"));
        assert_eq!(
            last["width"].as_u64().unwrap() as usize,
            saved.geometry.width()
        );
        assert_eq!(
            last["height"].as_u64().unwrap() as usize,
            saved.geometry.height()
        );
        let cells: Vec<i8> = last["data"]
            .as_array()
            .unwrap()
            .iter()
            .map(|v| v.as_i64().unwrap() as i8)
            .collect();
        assert!(
            cells == saved.cells,
            "{name}: the last map on the wire is not the saved map"
        );
    }
}

/// Runs `mrmap` with `args` in the background, to its end or until `limit`.
fn mrmap_within(
    args: &[&str],
    limit: Duration,
) -> std::thread::JoinHandle<(Option<i32>, String, String)> {
    let mut cmd = Command::new(env!("CARGO_BIN_EXE_mrmap"));
    cmd.args(args);
    std::thread::spawn(move || output_within(cmd, limit))
}

fn json_file(path: &Path) -> Value {
    serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap()
}

/// Runs `cmd`; the test fails with its stderr unless it succeeded.
fn succeeds(cmd: &mut Command) {
    let out = cmd.output().unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
}

/// Four processes on one DDS domain, as on four machines: the simulator publishing scans and
/// odometry only, each robot's SLAM in its own `mrmap robot`, and `mrmap merge-node` fusing the
/// maps they publish. The merged map must be the room, and robot_1's map frame where the starts
/// put it.
#[test]
fn robots_in_their_own_processes_map_and_the_node_merges_them() {
    let dir = tempfile::tempdir().unwrap();
    let domain = (40 + (std::process::id() + 110) % 150).to_string();
    let at = |name: &str| dir.path().join(name).to_string_lossy().into_owned();
    let (merged, robot_out) = (at("merged"), [at("robot_0"), at("robot_1")]);
    let node = mrmap_within(
        &[
            "merge-node",
            "--robots",
            "robot_0,robot_1",
            "--domain",
            &domain,
            "--duration",
            "55",
            "--out",
            &merged,
        ],
        Duration::from_secs(90),
    );
    let robots: Vec<_> = ["robot_0", "robot_1"]
        .iter()
        .zip(&robot_out)
        .map(|(name, out)| {
            mrmap_within(
                &[
                    "robot",
                    "--name",
                    name,
                    "--scenario",
                    "classroom-two",
                    "--domain",
                    &domain,
                    "--out",
                    out,
                ],
                Duration::from_secs(90),
            )
        })
        .collect();
    // Discovery first: scans are best effort, and the first would go to nobody.
    std::thread::sleep(Duration::from_secs(3));
    succeeds(
        Command::new(env!("CARGO_BIN_EXE_mrmap"))
            .args([
                "run",
                "classroom-two",
                "--quiet",
                "--ros2",
                "--robot-process",
            ])
            .args(["--domain", &domain, "--pace", "5", "--out", &at("run")]),
    );
    let report = json_file(&dir.path().join("run/report.json"));
    assert_eq!(report["robots_elsewhere"], true);
    assert!(
        !dir.path().join("run/robots").exists(),
        "the simulator mapped what the robot processes were to map"
    );
    let mut starts = Vec::new();
    for (k, robot) in robots.into_iter().enumerate() {
        let (code, _, stderr) = robot.join().unwrap();
        assert_eq!(code, Some(0), "robot_{k}: {stderr}");
        let name = format!("robot_{k}");
        let told = json_file(&dir.path().join(&name).join("robot.json"));
        let sent = report["robots"][k]["scans"].as_u64().unwrap();
        let mapped = told["scans_mapped"].as_u64().unwrap();
        // Best effort on one machine: all of them, or all but a handful.
        assert!(
            mapped + 5 >= sent && mapped <= sent,
            "{name}: {mapped} of {sent} scans mapped"
        );
        assert_eq!(told["mount_source"], "options");
        let s = &report["robots"][k]["start"];
        starts.push(Pose2::new(
            nalgebra::Vector2::new(s["x"].as_f64().unwrap(), s["y"].as_f64().unwrap()),
            s["theta"].as_f64().unwrap(),
        ));
    }
    let (code, _, stderr) = node.join().unwrap();
    assert_eq!(code, Some(0), "merge-node: {stderr}");
    let frames = json_file(&dir.path().join("merged/frames.json"));
    assert_eq!(frames["global_frame"], "map");
    let f = &frames["frames"]["robot_1/map"];
    let found = Pose2::new(
        nalgebra::Vector2::new(f["x"].as_f64().unwrap(), f["y"].as_f64().unwrap()),
        f["theta"].as_f64().unwrap(),
    );
    // Each SLAM map's frame is its robot's start; both robots' odometry is noisy.
    let truth = starts[0].inverse() * starts[1];
    let off = (found.translation.vector - truth.translation.vector).norm();
    let turn = angle_distance(found.rotation.angle(), truth.rotation.angle());
    assert!(
        off < 0.15 && turn < 1f64.to_radians(),
        "robot_1/map at {found:?}, truly {truth:?}: {off:.3} m, {:.2}°",
        turn.to_degrees()
    );
    let (x, y, theta) = xy_theta(&starts[0]);
    let pose = format!("{x},{y},{theta}");
    succeeds(
        Command::new(env!("CARGO_BIN_EXE_mrmap"))
            .args([
                "score",
                &at("merged/map.yaml"),
                "--truth",
                &at("run/truth.yaml"),
            ])
            .args(["--pose", &pose, "--json", &at("score.json")]),
    );
    let scored = json_file(&dir.path().join("score.json"));
    let f1 = scored["score"]["occupied_tol1"]["f1"].as_f64().unwrap();
    let coverage = scored["score"]["coverage"].as_f64().unwrap();
    assert!(
        f1 >= 0.95 && coverage >= 0.9,
        "merged map: occupied F1 (1 cell) {f1:.3}, coverage {coverage:.3}"
    );
}
