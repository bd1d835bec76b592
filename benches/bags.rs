//! Reading bags: 10 000 LaserScan messages of 360 beams with their odometry, from an MCAP bag and
//! from a SQLite3 bag, into what SLAM takes, against the same scans read from a CARMEN log (the
//! baseline, measured in the same run). And what recording a run as a bag costs: classroom-three
//! run with `--bag`, against the same run without.

use criterion::{Criterion, criterion_group, criterion_main};
use mrmap::pose::pose;
use mrmap::replay::read_recording;
use mrmap::ros2::{BagWriter, Header, LaserScan, Odometry, Pose3, Qos, RosMessage};
use std::fmt::Write as _;
use std::hint::black_box;
use std::path::Path;

const SCANS: usize = 10_000;
const BEAMS: usize = 360;

fn ranges(k: usize) -> Vec<f32> {
    (0..BEAMS)
        .map(|i| 1.0 + ((k * 7 + i * 13) % 800) as f32 * 0.01)
        .collect()
}

fn robot_pose(k: usize) -> mrmap::pose::Pose2 {
    let t = k as f64 * 0.01;
    pose(3.0 * t.cos(), 3.0 * t.sin(), t + 1.5)
}

/// The same scans as a CARMEN log (FLASER: 360 beams over 180°).
fn write_carmen(path: &Path) {
    let mut text = String::with_capacity(SCANS * BEAMS * 6);
    for k in 0..SCANS {
        let (x, y, th) = mrmap::pose::xy_theta(&robot_pose(k));
        let _ = write!(text, "FLASER {BEAMS}");
        for r in ranges(k) {
            let _ = write!(text, " {r:.2}");
        }
        let t = k as f64 * 0.1;
        let _ = writeln!(
            text,
            " {x:.6} {y:.6} {th:.6} {x:.6} {y:.6} {th:.6} {t:.3} bench {t:.3}"
        );
    }
    std::fs::write(path, text).unwrap();
}

fn scan(k: usize) -> (u64, LaserScan, Odometry) {
    let ns = k as u64 * 100_000_000;
    let increment = std::f32::consts::PI / BEAMS as f32;
    let scan = LaserScan {
        header: Header::at(ns, "laser"),
        angle_min: -std::f32::consts::FRAC_PI_2,
        angle_max: -std::f32::consts::FRAC_PI_2 + (BEAMS - 1) as f32 * increment,
        angle_increment: increment,
        range_max: 81.8,
        ranges: ranges(k),
        ..LaserScan::default()
    };
    let odom = Odometry {
        header: Header::at(ns, "odom"),
        child_frame_id: "laser".into(),
        pose: Pose3::from_planar(&robot_pose(k)),
        ..Odometry::default()
    };
    (ns, scan, odom)
}

fn write_mcap(path: &Path) {
    let mut w = BagWriter::create(path).unwrap();
    for k in 0..SCANS {
        let (ns, s, o) = scan(k);
        w.write("/scan", Qos::Sensor, ns, &s).unwrap();
        w.write("/odom", Qos::Reliable, ns, &o).unwrap();
    }
    w.finish().unwrap();
}

fn write_sqlite(path: &Path) {
    let db = rusqlite::Connection::open(path).unwrap();
    db.execute_batch(
        "CREATE TABLE topics(id INTEGER PRIMARY KEY, name TEXT NOT NULL, type TEXT NOT NULL,
             serialization_format TEXT NOT NULL, offered_qos_profiles TEXT NOT NULL);
         CREATE TABLE messages(id INTEGER PRIMARY KEY, topic_id INTEGER NOT NULL,
             timestamp INTEGER NOT NULL, data BLOB NOT NULL);
         CREATE INDEX timestamp_idx ON messages (timestamp ASC);
         INSERT INTO topics VALUES (1, '/scan', 'sensor_msgs/msg/LaserScan', 'cdr', '');
         INSERT INTO topics VALUES (2, '/odom', 'nav_msgs/msg/Odometry', 'cdr', '');
         BEGIN;",
    )
    .unwrap();
    for k in 0..SCANS {
        let (ns, s, o) = scan(k);
        for (topic, data) in [(1, s.to_cdr()), (2, o.to_cdr())] {
            db.execute(
                "INSERT INTO messages(topic_id, timestamp, data) VALUES (?1, ?2, ?3)",
                rusqlite::params![topic, ns as i64, data],
            )
            .unwrap();
        }
    }
    db.execute_batch("COMMIT;").unwrap();
}

fn reading(c: &mut Criterion) {
    let dir = tempfile::tempdir().unwrap();
    let (carmen, mcap, sqlite) = (
        dir.path().join("scans.log"),
        dir.path().join("scans.mcap"),
        dir.path().join("scans.db3"),
    );
    write_carmen(&carmen);
    write_mcap(&mcap);
    write_sqlite(&sqlite);
    let mut group = c.benchmark_group("read_10000_scans_of_360");
    group.sample_size(10);
    for (name, path) in [
        ("carmen (baseline)", &carmen),
        ("mcap", &mcap),
        ("sqlite3", &sqlite),
    ] {
        let read =
            || read_recording(path, None, None, Default::default(), &Default::default()).unwrap();
        assert_eq!(read().scans.len(), SCANS, "{name}");
        group.bench_function(name, |b| b.iter(|| black_box(read())));
    }
    group.finish();
}

fn recording(c: &mut Criterion) {
    let dir = tempfile::tempdir().unwrap();
    let mut group = c.benchmark_group("classroom_three_run");
    group.sample_size(10);
    for (name, bag) in [
        ("without bag (baseline)", None),
        ("with --bag", Some(dir.path().join("run.mcap"))),
    ] {
        group.bench_function(name, |b| {
            b.iter(|| {
                let scenario = mrmap::scenario::builtin::builtin("classroom-three")
                    .unwrap()
                    .unwrap();
                let opts = mrmap::run::RunOptions {
                    out: dir.path().join("out"),
                    seed: None,
                    duration: None,
                    progress: false,
                    bag: bag.clone(),
                    ros2: None,
                };
                black_box(mrmap::run::run(scenario, &opts).unwrap())
            })
        });
    }
    group.finish();
}

criterion_group!(benches, reading, recording);
criterion_main!(benches);
