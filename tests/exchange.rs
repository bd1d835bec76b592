//! Map exchange end to end: the seed's experiments (peer exchange along a chain, a centralized
//! server), a negative control that must never merge, mutual detection, determinism, and bad
//! exchange tables.

mod testenv;

use mrmap::merge::temporal::PairState;
use mrmap::run::{Report, RunOptions, run};
use mrmap::scenario::{Scenario, builtin};
use std::collections::BTreeMap;
use std::path::Path;
use testenv::TestEnv;

fn run_builtin(name: &str, out: &Path, duration: Option<f64>) -> Report {
    let scenario = builtin::builtin(name).unwrap().unwrap();
    run(
        scenario,
        &RunOptions {
            out: out.to_path_buf(),
            seed: None,
            duration,
            progress: false,
            bag: None,
            ros2: None,
        },
    )
    .unwrap()
}

fn events(dir: &Path) -> Vec<serde_json::Value> {
    std::fs::read_to_string(dir.join("events.jsonl"))
        .unwrap()
        .lines()
        .map(|l| serde_json::from_str(l).expect("each line is a JSON object"))
        .collect()
}

#[test]
fn classroom_three_merges_every_map_along_the_chain_within_a_degree_and_two_cells() {
    let dir = tempfile::tempdir().unwrap();
    let report = run_builtin("classroom-three", dir.path(), None);
    let cell = 0.04;
    // Every transform a merger used (valid after temporal validation) is within 1° and 2 cells.
    let mut used = 0;
    for m in &report.exchange.merges_over_time {
        if let (Some(r), Some(t)) = (m.valid_rotation_error_deg, m.valid_translation_error_m) {
            used += 1;
            assert!(
                r <= 1.0 && t <= 2.0 * cell,
                "{} at {}: {r}° {t} m",
                m.by,
                m.time
            );
        }
    }
    assert!(used >= 6, "only {used} validated transforms in use");
    // Temporal validation: no pair is valid at a merger on its first estimate.
    let mut seen: BTreeMap<(String, String, String), usize> = BTreeMap::new();
    for m in &report.exchange.merges_over_time {
        let k = seen
            .entry((m.by.clone(), m.a.clone(), m.b.clone()))
            .or_default();
        if *k == 0 {
            assert_eq!(m.state, PairState::Pending, "{m:?}");
        }
        *k += 1;
    }
    // The chain spreads knowledge: every robot ends with a map holding all three.
    for r in &report.robots {
        let merged = r
            .merged_map
            .as_ref()
            .expect("peer exchange gives merged maps");
        assert_eq!(merged.maps.len(), 3, "{}: {:?}", r.name, merged.maps);
        assert!(
            dir.path()
                .join(format!("robots/{}/merged.yaml", r.name))
                .exists()
        );
    }
    assert_eq!(report.global.merged.len(), 3);
    assert_eq!(report.global.resolution, 0.01);
    let f1 = report.global.map.occupied_tol1.f1;
    assert!(f1 >= 0.9, "global occupied F1 (1 cell) {f1}");
    assert!(report.global.map.coverage >= 0.9);
    for m in &report.merges {
        if let (Some(r), Some(t)) = (m.rotation_error_deg, m.translation_error_m) {
            assert!(r <= 1.0 && t <= 2.0 * cell, "{m:?}");
        }
    }
    // Events: sends, receives and merges, in time order, each a JSON object with its kind.
    let ev = events(dir.path());
    let kinds = |k: &str| ev.iter().filter(|e| e["event"] == k).count();
    assert!(
        kinds("send") >= 12 && kinds("receive") >= 12,
        "{} {}",
        kinds("send"),
        kinds("receive")
    );
    assert_eq!(kinds("merge"), report.exchange.merges_over_time.len());
    assert!(kinds("publish") >= 6 && kinds("first_sighting") >= 2);
    let times: Vec<f64> = ev.iter().map(|e| e["time"].as_f64().unwrap()).collect();
    assert!(times.windows(2).all(|w| w[0] <= w[1] + 1e-9));
    for e in ev.iter().filter(|e| e["event"] == "send") {
        assert!(e["bytes"].as_u64().unwrap() > 1000 && e["quality"].as_f64().unwrap() >= 0.3);
    }
    // The seed's figures: partial and merged maps at each first merge, the global map, the plot.
    let pictures: Vec<String> = std::fs::read_dir(dir.path().join("pictures"))
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    assert!(
        pictures
            .iter()
            .any(|p| p.contains("_merge_") && p.ends_with("s.png"))
    );
    assert!(pictures.iter().any(|p| p == "global_over_time.png"));
    assert!(pictures.iter().any(|p| p == "global.png"));
}

#[test]
fn robots_that_never_see_the_same_place_never_merge() {
    let dir = tempfile::tempdir().unwrap();
    let report = run_builtin("two-rooms", dir.path(), None);
    assert!(
        report.exchange.receives >= 4,
        "the maps must travel for this to test anything"
    );
    assert!(report.exchange.alignments >= 4);
    for m in &report.exchange.merges_over_time {
        assert_eq!(m.state, PairState::Pending, "{m:?}");
        assert_ne!(m.status, mrmap::merge::AlignStatus::Aligned, "{m:?}");
    }
    for r in &report.robots {
        assert_eq!(r.merged_map.as_ref().unwrap().maps, vec![r.name.clone()]);
    }
    assert_eq!(report.global.merged.len(), 1);
}

#[test]
fn a_centralized_server_publishes_the_global_map_at_its_rate() {
    let dir = tempfile::tempdir().unwrap();
    let report = run_builtin("arena1-two", dir.path(), None);
    let server: Vec<_> = report
        .exchange
        .timeline
        .iter()
        .filter(|t| t.by == "server")
        .collect();
    // 0.2 Hz: a global map every 5 s.
    let expected = (report.sim_seconds / 5.0).floor() as usize;
    assert!(
        server.len() + 1 >= expected && server.len() <= expected,
        "{} vs {expected}",
        server.len()
    );
    assert!(
        server
            .windows(2)
            .all(|w| (w[1].time - w[0].time - 5.0).abs() < 0.25)
    );
    assert_eq!(report.global.made_by, "server");
    assert_eq!(report.global.merged, vec!["robot_0", "robot_1"]);
    assert_eq!(
        report.global.width,
        report.global.height.max(report.global.width)
    );
    assert!(report.global.map.occupied_tol1.f1 >= 0.9);
}

/// Cells of robot_0's map within `radius` of robot_1's (still) body that robot_0 mapped as walls.
fn teammate_in_map(scenario: Scenario, radius: f64) -> (usize, u64) {
    let dir = tempfile::tempdir().unwrap();
    let other = scenario.robots[1].start.translation.vector;
    let start0 = scenario.robots[0].start;
    let report = run(
        scenario,
        &RunOptions {
            out: dir.path().to_path_buf(),
            seed: None,
            duration: Some(40.0),
            progress: false,
            bag: None,
            ros2: None,
        },
    )
    .unwrap();
    let map = mrmap::grid::MapServerMap::load(&dir.path().join("robots/robot_0/map.yaml"))
        .unwrap()
        .to_occupancy();
    let g = *map.geometry();
    let centre = start0.inverse() * nalgebra::Point2::from(other);
    let walls = (0..g.len())
        .filter(|&i| map.state(i) == mrmap::grid::CellState::Occupied)
        .filter(|&i| {
            let (c, r) = g.col_row(i);
            (g.from_cell_coords(c as f64 + 0.5, r as f64 + 0.5) - centre).norm() <= radius
        })
        .count();
    (walls, report.robots[0].masked_beams)
}

#[test]
fn mutual_detection_keeps_a_teammate_out_of_the_map_and_without_it_the_teammate_is_an_obstacle() {
    // arena1-two keeps detection off, as the seed's Figure 4.2d: robot_1 becomes a wall.
    let off = builtin::builtin("arena1-two").unwrap().unwrap();
    let radius = off.robots[1].radius + 0.03;
    let (walls_off, masked_off) = teammate_in_map(off.clone(), radius);
    assert!(
        walls_off >= 5,
        "robot_1 should be drawn as an obstacle: {walls_off} cells"
    );
    assert_eq!(masked_off, 0);
    let mut on = off;
    on.robots[0].fiducial = Some(mrmap::scenario::FiducialSpec::default());
    let (walls_on, masked_on) = teammate_in_map(on, radius);
    assert!(masked_on > 100, "{masked_on} beams masked");
    assert_eq!(
        walls_on, 0,
        "{walls_on} cells of robot_1 left with detection on"
    );
}

#[test]
fn the_same_exchange_gives_byte_identical_events_and_maps() {
    let dirs = [tempfile::tempdir().unwrap(), tempfile::tempdir().unwrap()];
    for d in &dirs {
        run_builtin("classroom-two", d.path(), Some(65.0));
    }
    for f in [
        "events.jsonl",
        "global.pgm",
        "robots/robot_0/merged.pgm",
        "robots/robot_1/merged.pgm",
    ] {
        let read = |d: &tempfile::TempDir| std::fs::read(d.path().join(f)).unwrap();
        assert_eq!(
            read(&dirs[0]),
            read(&dirs[1]),
            "{f} differs between identical runs"
        );
    }
}

#[test]
fn bad_exchange_tables_name_the_file_and_field_and_exit_with_code_2() {
    let env = TestEnv::new();
    env.write("w.png", testenv::box_world_png(200, 200, &[]));
    let base = r#"
world = { image = "w.png", resolution = 0.02 }
duration = 1.0
EXCHANGE
[[robots]]
name = "a"
start = { x = 1.0, y = 1.0 }
FIDUCIAL
[[robots]]
name = "b"
start = { x = 3.0, y = 1.0 }
"#;
    let cases = [
        ("[exchange]\npolicy = \"gossip\"\n", "", "exchange.policy"),
        (
            "[exchange]\npolicy = \"centralized\"\nrate_hz = 0\n",
            "",
            "exchange.rate_hz",
        ),
        (
            "[exchange]\npolicy = \"peer\"\nperiod_s = nan\n",
            "",
            "exchange.period_s",
        ),
        (
            "[exchange]\npolicy = \"peer\"\nrate_hz = 1\n",
            "",
            "exchange.rate_hz",
        ),
        (
            "[exchange]\npolicy = \"peer\"\nlink = { threshold = 1.5 }\n",
            "",
            "exchange.link.threshold",
        ),
        (
            "[exchange]\npolicy = \"peer\"\nlink = { wall_loss = 1.0 }\n",
            "",
            "exchange.link.wall_loss",
        ),
        (
            "[exchange]\npolicy = \"peer\"\nlink = { bandwidth_kbps = 0 }\n",
            "",
            "exchange.link.bandwidth_kbps",
        ),
        (
            "[exchange]\npolicy = \"peer\"\nfusion = \"min\"\n",
            "",
            "exchange.fusion",
        ),
        (
            "[exchange]\npolicy = \"peer\"\nlatency = 3\n",
            "",
            "latency",
        ),
        (
            "",
            "fiducial = { range = -1 }\n",
            "robots[0].fiducial.range",
        ),
        (
            "",
            "fiducial = { fov_deg = 400 }\n",
            "robots[0].fiducial.fov_deg",
        ),
    ];
    for (exchange, fiducial, field) in cases {
        let text = base
            .replace("EXCHANGE", exchange)
            .replace("FIDUCIAL", fiducial);
        env.write("s.toml", &text);
        let out = env.run(&["run", "s.toml", "--out", "res", "-q"]);
        assert_eq!(out.code, 2, "{field}: {}", out.stderr);
        assert!(
            out.stderr.contains("s.toml") && out.stderr.contains(field),
            "{field}: {}",
            out.stderr
        );
        assert!(
            !env.path().join("res").exists(),
            "{field}: output left behind"
        );
    }
    let twice = base
        .replace("EXCHANGE", "")
        .replace("FIDUCIAL", "")
        .replace("name = \"b\"", "name = \"a\"");
    env.write("s.toml", &twice);
    let out = env.run(&["run", "s.toml", "--out", "res", "-q"]);
    assert!(
        out.code == 2 && out.stderr.contains("robots[1].name"),
        "{}",
        out.stderr
    );
}
