//! `mrmap run` end to end: outputs, determinism, and a clear error (exit code 2, nothing written)
//! for every kind of bad input.

mod testenv;

use testenv::{TestEnv, box_world_png};

/// A 6 × 4 m world (0.02 m/pixel: 300 × 200 pixels) with a box at x ∈ [3, 3.4] m, y ∈ [2.4, 3.2] m.
fn setup(env: &TestEnv) {
    env.write("w.png", box_world_png(300, 200, &[(150, 40, 170, 80)]));
}

const GOOD: &str = r#"
seed = 5
duration = 3.0
world = { image = "w.png", resolution = 0.02 }

[[robots]]
name = "a"
start = { x = 1.0, y = 1.0, theta_deg = 0 }
script = [ { v = 0.3, w = 0.2, duration = 2.0 }, { goto = [2.0, 2.0] } ]

[[robots]]
name = "b"
start = { x = 2.0, y = 1.0, theta_deg = 90 }
"#;

#[test]
fn run_writes_every_output_and_a_report() {
    let env = TestEnv::new();
    setup(&env);
    env.write("s.toml", GOOD);
    let out = env.run(&["run", "s.toml", "--out", "res", "-q"]);
    assert_eq!(out.code, 0, "{}", out.stderr);
    assert!(out.stdout.contains("real time"), "{}", out.stdout);
    let res = env.path().join("res");
    for f in [
        "truth.yaml",
        "truth.pgm",
        "trajectories.csv",
        "scans.log",
        "report.json",
        "global.yaml",
        "global.pgm",
        "robots/a/map.yaml",
        "robots/b/trajectory.csv",
        "pictures/global.png",
        "pictures/a_map.png",
        "pictures/b_vs_truth.png",
        "pictures/truth_trajectories.png",
    ] {
        assert!(res.join(f).is_file(), "{f} missing");
    }
    let report: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(res.join("report.json")).unwrap()).unwrap();
    assert_eq!(report["scenario"], "s");
    assert_eq!(report["seed"], 5);
    assert!((report["sim_seconds"].as_f64().unwrap() - 3.0).abs() < 1e-9);
    assert!(report["realtime_factor"].as_f64().unwrap() > 1.0);
    let robots = report["robots"].as_array().unwrap();
    assert_eq!(robots.len(), 2);
    assert_eq!(robots[1]["name"], "b");
    assert!(
        (robots[1]["start_pose_world"]["theta"].as_f64().unwrap() - std::f64::consts::FRAC_PI_2)
            .abs()
            < 1e-12
    );
    assert!(robots[0]["distance_m"].as_f64().unwrap() > 0.4);
    for r in robots {
        assert!(r["map"]["occupied_tol1"]["f1"].as_f64().is_some());
        assert!(r["slam"]["ate"]["rmse_m"].as_f64().is_some());
    }
    assert!(report["global"]["map"]["coverage"].as_f64().is_some());
    let merges = report["merges"].as_array().unwrap();
    assert_eq!(merges.len(), 1);
    assert_eq!(merges[0]["a"], "a");
    assert!(merges[0]["truth"]["x"].as_f64().is_some());
    assert_eq!(robots[1]["distance_m"].as_f64().unwrap(), 0.0);
    // 3 s at dt 0.1: 31 rows per robot (t = 0 included), 30 scans per robot.
    let rows = std::fs::read_to_string(res.join("trajectories.csv"))
        .unwrap()
        .lines()
        .count();
    assert_eq!(rows, 1 + 2 * 31);
    let log = mrmap::io::scan_log::read(&res.join("scans.log")).unwrap();
    assert_eq!(log.scans.len(), 60);
    let truth = mrmap::grid::MapServerMap::load(&res.join("truth.yaml")).unwrap();
    assert_eq!(
        (truth.geometry.width(), truth.geometry.height()),
        (300, 200)
    );
}

#[test]
fn same_scenario_and_seed_give_byte_identical_outputs() {
    let env = TestEnv::new();
    setup(&env);
    env.write("s.toml", GOOD);
    for dir in ["one", "two"] {
        assert_eq!(env.run(&["run", "s.toml", "--out", dir, "-q"]).code, 0);
    }
    assert_eq!(
        env.run(&["run", "s.toml", "--out", "three", "-q", "--seed", "6"])
            .code,
        0
    );
    let robot_files = ["map.yaml", "map.pgm", "trajectory.csv"]
        .iter()
        .flat_map(|f| ["a", "b"].map(|r| format!("robots/{r}/{f}")));
    let files: Vec<String> = [
        "truth.yaml",
        "truth.pgm",
        "trajectories.csv",
        "scans.log",
        "global.yaml",
        "global.pgm",
        "pictures/global.png",
    ]
    .iter()
    .map(|s| s.to_string())
    .chain(robot_files)
    .collect();
    for f in &files {
        let f = f.as_str();
        let read = |d: &str| std::fs::read(env.path().join(d).join(f)).unwrap();
        assert_eq!(
            read("one"),
            read("two"),
            "{f} differs between identical runs"
        );
        if f == "scans.log" || f == "trajectories.csv" {
            assert_ne!(
                read("one"),
                read("three"),
                "{f} does not depend on the seed"
            );
        }
    }
}

/// The robots' SLAM and the exchange's alignments run in parallel; what they make must not
/// depend on how many threads ran them or which finished first.
#[test]
fn outputs_do_not_depend_on_how_many_threads_ran() {
    let env = TestEnv::new();
    for (dir, threads) in [("serial", "1"), ("parallel", "4")] {
        let out = env.run_with(
            &[
                "run",
                "classroom-three",
                "--out",
                dir,
                "--duration",
                "61",
                "-q",
            ],
            &[("MRMAP_THREADS", threads)],
        );
        assert_eq!(out.code, 0, "{}", out.stderr);
    }
    let read = |d: &str, f: &str| std::fs::read(env.path().join(d).join(f)).unwrap();
    let events = String::from_utf8(read("serial", "events.jsonl")).unwrap();
    assert!(
        events.contains("\"merge\""),
        "the run merged nothing: {events}"
    );
    for f in [
        "events.jsonl",
        "global.pgm",
        "trajectories.csv",
        "robots/robot_0/map.pgm",
        "robots/robot_1/merged.pgm",
        "robots/robot_2/trajectory.csv",
    ] {
        assert_eq!(
            read("serial", f),
            read("parallel", f),
            "{f} differs between 1 and 4 threads"
        );
    }
}

#[test]
fn built_in_scenario_runs_by_name() {
    let env = TestEnv::new();
    let out = env.run(&["run", "arena1-two", "--out", "a", "--duration", "1", "-q"]);
    assert_eq!(out.code, 0, "{}", out.stderr);
    assert!(env.path().join("a/report.json").is_file());
}

/// A file to write beside the scenario: name and bytes.
type ExtraFile<'a> = Option<(&'a str, &'a [u8])>;

/// Each bad input: (what to write as the scenario, extra files, text the error must contain).
#[test]
fn bad_input_gets_a_clear_error_exit_code_2_and_no_output() {
    let cases: Vec<(String, ExtraFile, &str)> = vec![
        (GOOD.replace("w.png", "missing.png"), None, "missing.png"),
        (
            GOOD.replace("w.png", "junk.png"),
            Some(("junk.png", b"not an image at all")),
            "junk.png",
        ),
        (
            GOOD.replace("resolution = 0.02", "resolution = 0"),
            None,
            "world.resolution",
        ),
        (
            GOOD.replace("resolution = 0.02", "resolution = -0.02"),
            None,
            "world.resolution",
        ),
        (
            GOOD.replace("x = 1.0, y = 1.0", "x = 3.2, y = 2.8"),
            None,
            "robots[0].start: robot `a` at (3.2, 2.8) with radius 0.18 m overlaps a wall",
        ),
        (
            GOOD.replace("x = 1.0, y = 1.0", "x = 8.0, y = 1.0"),
            None,
            "robots[0].start: robot `a` at (8, 1) is outside the world",
        ),
        (
            GOOD.replace("x = 2.0, y = 1.0", "x = 1.2, y = 1.0"),
            None,
            "robots[1].start: robot `b` overlaps robots[0]",
        ),
        (
            GOOD.replace("x = 1.0, y = 1.0", "x = nan, y = 1.0"),
            None,
            "robots[0].start.x",
        ),
        (
            GOOD.replace("duration = 3.0", "duration = inf"),
            None,
            "duration",
        ),
        (
            GOOD.replace("seed = 5", "seed = 5\nspeed = 2"),
            None,
            "unknown field `speed`",
        ),
        (
            GOOD.replace("{ goto = [2.0, 2.0] }", "{ goto = [2.0] }"),
            None,
            "goto",
        ),
        (
            GOOD.replace("{ goto = [2.0, 2.0] }", "{ v = 1.0 }"),
            None,
            "robots[0].script[1]",
        ),
        (
            GOOD.replace("w = 0.2, duration = 2.0", "w = 0.2, duration = -2.0"),
            None,
            "robots[0].script[0].duration",
        ),
        (
            GOOD.replace("name = \"b\"", "name = \"a\""),
            None,
            "robots[1].name",
        ),
        ("this is [not toml".to_string(), None, "invalid scenario"),
    ];
    for (scenario, extra, expect) in cases {
        let env = TestEnv::new();
        setup(&env);
        if let Some((name, bytes)) = extra {
            env.write(name, bytes);
        }
        env.write("s.toml", &scenario);
        let out = env.run(&["run", "s.toml", "--out", "res", "-q"]);
        assert_eq!(
            out.code, 2,
            "expected exit 2 for `{expect}`: {}",
            out.stderr
        );
        assert!(
            out.stderr.contains(expect),
            "expected `{expect}` in: {}",
            out.stderr
        );
        assert!(
            out.stderr.contains("s.toml") || out.stderr.contains(".png"),
            "error names no file: {}",
            out.stderr
        );
        assert!(!out.stderr.contains("panicked"), "{}", out.stderr);
        let left: Vec<_> = std::fs::read_dir(env.path())
            .unwrap()
            .map(|e| e.unwrap().file_name())
            .collect();
        assert!(
            !env.path().join("res").exists(),
            "output written for `{expect}`: {left:?}"
        );
        assert!(
            left.iter().all(|n| !n.to_string_lossy().starts_with('.')),
            "staging left behind: {left:?}"
        );
    }
}

#[test]
fn bad_flags_and_missing_files_exit_with_code_2() {
    let env = TestEnv::new();
    let out = env.run(&["run", "nowhere.toml", "--out", "res"]);
    assert_eq!(out.code, 2);
    assert!(
        out.stderr.contains("nowhere.toml") && out.stderr.contains("no such scenario"),
        "{}",
        out.stderr
    );
    let out = env.run(&["run", "arena1-two", "--duration", "-3", "--out", "res"]);
    assert_eq!(out.code, 2);
    assert!(out.stderr.contains("--duration"), "{}", out.stderr);
    let out = env.run(&["run", "arena1-two", "--seed", "abc"]);
    assert_eq!(out.code, 2);
    assert!(!env.path().join("res").exists());
    // An output directory that is not an earlier output is never replaced.
    env.write("precious/thesis.tex", "years of work");
    let out = env.run(&["run", "arena1-two", "--duration", "1", "--out", "precious"]);
    assert_eq!(out.code, 2, "{}", out.stderr);
    assert!(
        out.stderr.contains("precious") && out.stderr.contains("not an earlier output"),
        "{}",
        out.stderr
    );
    assert!(env.path().join("precious/thesis.tex").is_file());
    let out = env.run(&["run", "arena1-two", "--duration", "1", "--out", "."]);
    assert_eq!(out.code, 2, "{}", out.stderr);
    assert!(env.path().join("precious/thesis.tex").is_file());
}

#[test]
fn a_closed_stdout_ends_the_program_quietly_instead_of_panicking() {
    let env = TestEnv::new();
    let mut child = std::process::Command::new(env!("CARGO_BIN_EXE_mrmap"))
        .args(["run", "arena1-two", "--out", "a", "--duration", "1", "-q"])
        .current_dir(env.path())
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    // Nobody reads the summary: closing the pipe makes the first print fail.
    drop(child.stdout.take());
    let out = child.wait_with_output().unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(!stderr.contains("panicked"), "{stderr}");
}

#[test]
fn view_checks_its_input_and_without_the_viewer_says_how_to_get_it() {
    let env = TestEnv::new();
    let out = env.run(&["view", "nowhere.toml"]);
    assert_eq!(out.code, 2);
    assert!(out.stderr.contains("nowhere.toml"), "{}", out.stderr);
    let out = env.run(&["view", "arena1-two", "--speed", "0"]);
    assert_eq!(out.code, 2);
    // With the viewer built in, a valid call would open a window (tests/viewer.rs checks the
    // no-display case); without it, one line says how to build it.
    if !cfg!(feature = "viewer") {
        let out = env.run(&["view", "arena1-two"]);
        assert_eq!(out.code, 2);
        assert_eq!(out.stderr.lines().count(), 1, "{}", out.stderr);
        assert!(out.stderr.contains("--features viewer"), "{}", out.stderr);
    }
}

#[cfg(unix)]
#[test]
fn a_file_size_limit_crossed_mid_run_is_a_clear_error_and_leaves_nothing() {
    let env = TestEnv::new();
    // 300 KiB: classroom-three's 20 s write more than that (its scan log alone), whichever file
    // crosses it first.
    for extra in [&[][..], &["--bag", "run.mcap"][..]] {
        let out = std::process::Command::new("sh")
            .arg("-c")
            .arg("ulimit -f 300 && exec \"$0\" \"$@\"")
            .arg(env!("CARGO_BIN_EXE_mrmap"))
            .args([
                "run",
                "classroom-three",
                "--duration",
                "20",
                "--quiet",
                "--out",
                "res",
            ])
            .args(extra)
            .current_dir(env.path())
            .output()
            .unwrap();
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(1), "{extra:?}: {stderr}");
        assert!(
            stderr.contains("cannot write") && stderr.contains("File too large"),
            "{stderr}"
        );
        let left: Vec<String> = std::fs::read_dir(env.path())
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
            .collect();
        assert!(left.is_empty(), "{extra:?} left {left:?}");
    }
}
