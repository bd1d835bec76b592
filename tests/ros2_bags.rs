//! ROS 2 bags, checked against an independent implementation: `rosbags` (pure Python, from PyPI)
//! writes bags from a shared CARMEN log for `mrmap slam`, and reads every bag `mrmap run --bag`
//! writes (`tests/ros2/bagtool.py`). `.ci/run` makes its Python environment in
//! `target/test-venv`; elsewhere set `MRMAP_TEST_PYTHON` to a Python with rosbags and numpy.
//! Without one these tests say so and pass, except under CI (`CI` set), where they fail.

mod testenv;

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn mrmap() -> Command {
    Command::new(env!("CARGO_BIN_EXE_mrmap"))
}

fn shared_log(name: &str) -> Option<PathBuf> {
    let p = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../shared/data/laser")
        .join(name);
    p.is_file().then_some(p)
}

fn python() -> Option<PathBuf> {
    testenv::test_python("rosbags, numpy")
}

fn bagtool(python: &Path, args: &[&str]) -> Output {
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/ros2/bagtool.py");
    let out = Command::new(python)
        .arg(script)
        .args(args)
        .output()
        .expect("python runs");
    assert!(
        out.status.success(),
        "bagtool {args:?}: {}{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    out
}

fn run_ok(cmd: &mut Command) -> Output {
    let out = cmd.output().expect("mrmap runs");
    assert!(
        out.status.success(),
        "{cmd:?}: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    out
}

fn trajectory(dir: &Path) -> Vec<(f64, f64, f64)> {
    std::fs::read_to_string(dir.join("trajectory.csv"))
        .unwrap()
        .lines()
        .skip(1)
        .map(|l| {
            let f: Vec<f64> = l.split(',').map(|v| v.parse().unwrap()).collect();
            (f[1], f[2], f[3])
        })
        .collect()
}

#[test]
fn a_run_recorded_as_a_bag_opens_in_rosbags_with_the_run_s_maps() {
    let Some(python) = python() else { return };
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("out");
    let bag = dir.path().join("run.mcap");
    run_ok(
        mrmap()
            .args([
                "run",
                "classroom-three",
                "--quiet",
                "--duration",
                "40",
                "--out",
            ])
            .arg(&out)
            .arg("--bag")
            .arg(&bag),
    );
    // Decodes every message with Humble's types and with the bag's own schemas, checks the
    // counts against report.json and the stamps, and the last /<robot>/map against map.yaml.
    let checked = bagtool(
        &python,
        &["check", bag.to_str().unwrap(), out.to_str().unwrap()],
    );
    let line = String::from_utf8_lossy(&checked.stdout);
    assert!(line.contains("\"/robot_2/scan\""), "{line}");

    // The bag feeds mrmap back: SLAM on one robot's scans, measured against its ground truth,
    // and a merge of the maps on its topics.
    let slam = dir.path().join("slam");
    run_ok(
        mrmap()
            .arg("slam")
            .arg(&bag)
            .args(["--robot", "robot_1", "--out"])
            .arg(&slam),
    );
    let report: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(slam.join("slam.json")).unwrap()).unwrap();
    assert_eq!(report["format"], "rosbag2");
    let ate = report["ate"]["rmse_m"].as_f64().unwrap();
    let odometry_ate = report["odometry_ate"]["rmse_m"].as_f64().unwrap();
    assert!(
        ate < 0.1 && ate < odometry_ate / 3.0,
        "slam {ate} m, odometry {odometry_ate} m"
    );
    let merged = dir.path().join("merged/map.yaml");
    let merge_json = dir.path().join("merge.json");
    let spec = |t: &str| format!("{}:{t}", bag.display());
    run_ok(
        mrmap()
            .arg("merge")
            .args(["/robot_0/map", "/robot_1/map", "/robot_2/map"].map(spec))
            .arg("--out")
            .arg(&merged)
            .arg("--json")
            .arg(&merge_json),
    );
    let run: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("report.json")).unwrap()).unwrap();
    let merge: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&merge_json).unwrap()).unwrap();
    let start = |i: usize| {
        let p = &run["robots"][i]["start_pose_world"];
        mrmap::pose::pose(
            p["x"].as_f64().unwrap(),
            p["y"].as_f64().unwrap(),
            p["theta"].as_f64().unwrap(),
        )
    };
    for i in 1..3 {
        let truth = start(0).inverse() * start(i);
        let t = &merge["transforms"][i];
        let dx = t["x"].as_f64().unwrap() - truth.translation.x;
        let dy = t["y"].as_f64().unwrap() - truth.translation.y;
        let dth = mrmap::pose::angle_distance(t["theta"].as_f64().unwrap(), truth.rotation.angle());
        assert!(
            dx.hypot(dy) < 0.1 && dth < 1f64.to_radians(),
            "map {i} placed {dx:.3}, {dy:.3}, {dth:.4} rad off the truth"
        );
    }
}

#[test]
fn a_carmen_log_written_as_a_bag_by_rosbags_maps_as_the_log_does() {
    let Some(python) = python() else { return };
    let Some(log) = shared_log("aces-corrected.log.gz") else {
        eprintln!("skipped: ../shared/data/laser is not here");
        return;
    };
    let dir = tempfile::tempdir().unwrap();
    let reference = dir.path().join("from-log");
    // With loop closure, as a user maps: a closure accepted at its threshold in one and refused in
    // the other would part the trajectories by centimetres.
    run_ok(mrmap().arg("slam").arg(&log).arg("--out").arg(&reference));
    let expected = trajectory(&reference);
    let closures = |dir: &Path| {
        let report: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(dir.join("slam.json")).unwrap()).unwrap();
        let accepted = report["loop_closure"]["closures_accepted"]
            .as_u64()
            .unwrap();
        // Which scans each closure joins; its score may differ in the last digits.
        let joined: Vec<(u64, u64)> = report["closures"]
            .as_array()
            .unwrap()
            .iter()
            .map(|c| (c["scan"].as_u64().unwrap(), c["anchor"].as_u64().unwrap()))
            .collect();
        (accepted, joined)
    };
    let expected_closures = closures(&reference);
    assert!(
        expected_closures.0 >= 10,
        "ACES closes its loops: {} closures",
        expected_closures.0
    );
    // Odometry as a topic, or as /tf (found without being asked: the bag has no Odometry topic).
    for (storage, extra) in [
        ("mcap", None),
        ("sqlite3", None),
        ("mcap", Some("--zstd")),
        ("sqlite3", Some("--tf")),
    ] {
        let bag = dir
            .path()
            .join(format!("aces-{storage}{}", extra.unwrap_or("")));
        let mut args = vec![
            "from-carmen",
            log.to_str().unwrap(),
            bag.to_str().unwrap(),
            "--storage",
            storage,
        ];
        args.extend(extra);
        bagtool(&python, &args);
        let out = dir
            .path()
            .join(format!("slam-{storage}{}", extra.unwrap_or("")));
        run_ok(mrmap().arg("slam").arg(&bag).arg("--out").arg(&out));
        assert_eq!(
            closures(&out),
            expected_closures,
            "{storage} {extra:?}: the closures the log's own mapping accepted"
        );
        let got = trajectory(&out);
        assert_eq!(got.len(), expected.len(), "{storage}: one pose per scan");
        let worst = got
            .iter()
            .zip(&expected)
            .map(|(a, b)| (a.0 - b.0).hypot(a.1 - b.1))
            .fold(0.0, f64::max);
        assert!(
            worst < 0.01,
            "{storage} {extra:?}: {worst} m from the log's trajectory"
        );
    }
}

fn refused(cmd: &mut Command, expect: &[&str]) {
    let out = cmd.output().unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{cmd:?}: {err}");
    assert!(!err.contains("panicked"), "{err}");
    for e in expect {
        assert!(err.contains(e), "`{e}` not in: {err}");
    }
}

#[test]
fn broken_bags_are_refused_naming_the_file_and_the_topic() {
    let Some(python) = python() else { return };
    let Some(log) = shared_log("aces-corrected.log.gz") else {
        return;
    };
    let dir = tempfile::tempdir().unwrap();
    let make = |name: &str, broken: Option<&str>| {
        let bag = dir.path().join(name);
        let mut args = vec!["from-carmen", log.to_str().unwrap(), bag.to_str().unwrap()];
        if let Some(b) = broken {
            args.extend(["--break", b]);
        }
        bagtool(&python, &args);
        bag
    };
    let out = dir.path().join("slam");
    let slam = |bag: &Path| {
        let mut c = mrmap();
        c.arg("slam").arg(bag).arg("--out").arg(&out);
        c
    };
    let good = make("good", None);
    refused(
        slam(&good).args(["--scan", "/odom"]),
        &[
            "good",
            "topic /odom is of type nav_msgs/msg/Odometry, not sensor_msgs/msg/LaserScan",
        ],
    );
    refused(
        slam(&good).args(["--scan", "/nope"]),
        &["no topic /nope", "/scan (sensor_msgs/msg/LaserScan)"],
    );
    refused(
        &mut slam(&make("no-scans", Some("no-scans"))),
        &["no-scans", "no sensor_msgs/msg/LaserScan topic"],
    );
    refused(
        &mut slam(&make("short", Some("short-cdr"))),
        &[
            "short",
            "topic /scan: message 3 is not a sensor_msgs/msg/LaserScan",
        ],
    );
    refused(
        &mut slam(&make("count", Some("ranges-count"))),
        &[
            "count",
            "topic /scan: message 5 has 170 ranges, but its angles",
        ],
    );
    // A bag cut in the middle of its file.
    let file = good.join("good.mcap");
    let bytes = std::fs::read(&file).unwrap();
    std::fs::write(&file, &bytes[..bytes.len() / 2]).unwrap();
    refused(&mut slam(&good), &["good.mcap", "MCAP"]);
    assert!(!out.exists(), "nothing written for a refused bag");
}
