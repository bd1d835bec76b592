//! Stage worldfiles run as they are (`mrmap run X.world`): Stage's own worlds in
//! `../shared/data/stage-worlds/` (skipped where the shared data is absent), robots placed exactly
//! where the worldfile puts them, the wander controller keeping them moving, and a clear error
//! (file, line, exit code 2) for each kind of broken world.

mod testenv;

use mrmap::grid::CellState;
use mrmap::pose::position;
use mrmap::robot::RobotAgent;
use mrmap::scenario::{builtin, stage_world};
use mrmap::sim::Simulation;
use std::path::{Path, PathBuf};
use testenv::TestEnv;

fn stage_worlds() -> Option<PathBuf> {
    let dir = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../shared/data/stage-worlds");
    dir.join("simple.world").exists().then_some(dir)
}

fn report(dir: &Path) -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(dir.join("report.json")).unwrap()).unwrap()
}

#[test]
fn robots_start_exactly_at_their_worldfile_poses() {
    let Some(dir) = stage_worlds() else { return };
    let (scenario, _) = stage_world::load(&dir.join("simple.world"), None).unwrap();
    let world = builtin::load_world(&scenario).unwrap();
    let sim = Simulation::new(&scenario, &world).unwrap();
    // simple.world: r0 at [ -6.946 -6.947 0 45 ], r1 at [ -3.946 -6.947 0 45 ].
    for (i, (x, y)) in [(-6.946, -6.947), (-3.946, -6.947)].into_iter().enumerate() {
        let truth = sim.truth(i).pose;
        assert_eq!(position(&truth).coords.as_slice(), &[x, y]);
        assert!((truth.rotation.angle() - 45f64.to_radians()).abs() < 1e-15);
    }
    // The cave is 16 m square, centred on the origin, cut at `resolution 0.02`.
    let g = world.geometry();
    assert_eq!((g.width(), g.height(), g.resolution()), (800, 800, 0.02));
    let o = g.origin().translation.vector;
    assert!((o.x + 8.0).abs() < 1e-12 && (o.y + 8.0).abs() < 1e-12);
}

/// Ten simulated minutes of wandering in the cave: no robot stands still for 10 s, and each maps
/// the part of the cave it saw.
#[test]
fn simple_world_robots_wander_ten_minutes_and_map_the_cave() {
    let Some(dir) = stage_worlds() else { return };
    let (scenario, _) = stage_world::load(&dir.join("simple.world"), None).unwrap();
    let world = builtin::load_world(&scenario).unwrap();
    let mut sim = Simulation::new(&scenario, &world).unwrap();
    let steps = (600.0 / sim.dt()).round() as usize;
    let window = (10.0 / sim.dt()).round() as usize;
    let mut paths: Vec<Vec<_>> = vec![Vec::with_capacity(steps); sim.robot_count()];
    for _ in 0..steps {
        sim.step();
        for (i, path) in paths.iter_mut().enumerate() {
            path.push(position(&sim.truth(i).pose));
        }
    }
    for (i, path) in paths.iter().enumerate() {
        let stuck = path
            .windows(window)
            .map(|w| w.iter().map(|p| (p - w[0]).norm()).fold(0.0, f64::max))
            .fold(f64::INFINITY, f64::min);
        assert!(
            stuck > 0.3,
            "robot {i} moved at most {stuck:.3} m in some 10 s"
        );
        assert!(sim.truth(i).distance > 100.0, "{}", sim.truth(i).distance);
    }

    let env = TestEnv::new();
    let world_arg = dir.join("simple.world");
    let out = env.run(&[
        "run",
        world_arg.to_str().unwrap(),
        "--duration",
        "600",
        "--out",
        "res",
        "-q",
    ]);
    assert_eq!(out.code, 0, "{}", out.stderr);
    assert!(
        out.stderr.contains("not honoured") && out.stderr.contains("localization_origin"),
        "{}",
        out.stderr
    );
    let r = report(&env.path().join("res"));
    for robot in r["robots"].as_array().unwrap() {
        // The pioneers localise by "gps", exact odometry, and their SLAM is told so: issue #20
        // asks for occupied F1 (1 cell) of 0.9 (0.80 when matching could slide them along walls).
        let f1 = robot["map"]["occupied_tol1"]["f1"].as_f64().unwrap();
        let ate = robot["slam"]["ate"]["rmse_m"].as_f64().unwrap();
        assert!(
            f1 >= 0.9 && ate < 0.05,
            "{}: F1 (1 cell) {f1}, ATE {ate}",
            robot["name"]
        );
    }
}

/// Autolab's thirty chatterboxes wander and map (in the library: a run's cost there is the final
/// merge of 435 pairs, not the simulation); willow's erratic runs end to end.
#[test]
fn autolab_and_willow_run_and_map() {
    let Some(dir) = stage_worlds() else { return };
    let (scenario, _) = stage_world::load(&dir.join("autolab.world"), None).unwrap();
    assert_eq!(scenario.robots.len(), 30);
    let world = builtin::load_world(&scenario).unwrap();
    let mut sim = Simulation::new(&scenario, &world).unwrap();
    let mut robots: Vec<RobotAgent> = scenario
        .robots
        .iter()
        .enumerate()
        .map(|(i, spec)| RobotAgent::new(i, spec))
        .collect();
    while sim.time() < 10.0 {
        for reading in sim.step() {
            robots[reading.robot].observe(&reading);
        }
    }
    // Thirty robots in one lab get in each other's way; together they still cover ground.
    let travelled: f64 = (0..30).map(|i| sim.truth(i).distance).sum();
    assert!(travelled > 30.0, "autolab: {travelled} m");
    for r in &robots {
        let map = r.slam().map().expect("a map after 10 s");
        let known = map
            .states()
            .iter()
            .filter(|s| **s != CellState::Unknown)
            .count();
        assert!(known > 1000, "autolab {}: {known} known cells", r.name);
    }

    let env = TestEnv::new();
    let arg = dir.join("willow-erratic.world");
    let out = env.run(&[
        "run",
        arg.to_str().unwrap(),
        "--duration",
        "60",
        "--out",
        "w",
        "-q",
    ]);
    assert_eq!(out.code, 0, "{}", out.stderr);
    let r = report(&env.path().join("w"));
    let era = &r["robots"][0];
    assert!(era["distance_m"].as_f64().unwrap() > 5.0, "{era}");
    let f1 = era["map"]["occupied_tol1"]["f1"].as_f64().unwrap();
    assert!(f1 > 0.9, "willow: F1 (1 cell) {f1}");
}

#[test]
fn convert_writes_a_scenario_that_runs_the_same() {
    let Some(dir) = stage_worlds() else { return };
    let env = TestEnv::new();
    let world = dir.join("simple.world");
    let out = env.run(&["convert", world.to_str().unwrap(), "--out", "simple.toml"]);
    assert_eq!(out.code, 0, "{}", out.stderr);
    let text = std::fs::read_to_string(env.path().join("simple.toml")).unwrap();
    assert!(
        text.contains("stage_floorplan") && text.contains("wander = true"),
        "{text}"
    );
    for (arg, out_dir) in [(world.to_str().unwrap(), "a"), ("simple.toml", "b")] {
        let out = env.run(&["run", arg, "--duration", "20", "--out", out_dir, "-q"]);
        assert_eq!(out.code, 0, "{}", out.stderr);
    }
    for file in ["robots/r0/map.pgm", "trajectories.csv", "scans.log"] {
        let a = std::fs::read(env.path().join("a").join(file)).unwrap();
        let b = std::fs::read(env.path().join("b").join(file)).unwrap();
        assert!(
            a == b,
            "{file} differs between the world and its conversion"
        );
    }
}

#[test]
fn broken_worlds_name_the_file_and_the_line() {
    let env = TestEnv::new();
    env.write(
        "room.png",
        testenv::box_world_png(100, 100, &[(40, 40, 50, 50)]),
    );
    let good = "floorplan_like( bitmap \"room.png\" size [5 5 1] boundary 1 )\nposition( name \"r\" pose [ -1 -1 0 0 ] )\n";
    env.write(
        "good.world",
        format!("define floorplan_like model ( color \"gray\" )\n{good}"),
    );
    let out = env.run(&["run", "good.world", "--duration", "2", "--out", "ok", "-q"]);
    assert_eq!(out.code, 0, "{}", out.stderr);
    let cases = [
        (
            "include \"missing.inc\"\n",
            "bad1.world: line 1",
            "missing.inc",
        ),
        (
            "\n\nmodel( bitmap \"gone.png\" size [5 5 1] )\nposition( )\n",
            "bad2.world: line 3",
            "gone.png",
        ),
        (
            "robot( pose [0 0 0 0] )\n",
            "bad3.world: line 1",
            "unknown model type `robot`",
        ),
        ("model(\n  size [1 2\n", "bad4.world: line 2", "not closed"),
    ];
    for (k, (text, place, what)) in cases.into_iter().enumerate() {
        let name = format!("bad{}.world", k + 1);
        env.write(&name, text);
        let out = env.run(&["run", &name, "--out", "never", "-q"]);
        assert_eq!(out.code, 2, "{name}: {}", out.stderr);
        assert!(
            out.stderr.contains(place) && out.stderr.contains(what),
            "{name}: {}",
            out.stderr
        );
        assert!(!env.path().join("never").exists());
    }
}
