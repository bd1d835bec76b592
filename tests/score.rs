//! `mrmap score` end to end: a simulated robot's map scored with its true pose and with `--align`,
//! the picture written, and bad input refused with exit code 2.

mod testenv;

use testenv::TestEnv;

fn run_arena(env: &TestEnv) -> serde_json::Value {
    let r = env.run(&[
        "run",
        "arena1-two",
        "--out",
        "sim",
        "-q",
        "--duration",
        "40",
    ]);
    assert_eq!(r.code, 0, "{}", r.stderr);
    serde_json::from_slice(&std::fs::read(env.path().join("sim/report.json")).unwrap()).unwrap()
}

#[test]
fn a_robot_map_scores_the_same_as_in_the_run_report_and_aligns_to_its_true_pose() {
    let env = TestEnv::new();
    let report = run_arena(&env);
    let robot = &report["robots"][0];
    let p = &robot["start_pose_world"];
    let pose = format!(
        "{},{},{}",
        p["x"].as_f64().unwrap(),
        p["y"].as_f64().unwrap(),
        p["theta"].as_f64().unwrap()
    );
    let map = "sim/robots/robot_0/map.yaml";
    let r = env.run(&[
        "score",
        map,
        "--truth",
        "sim/truth.yaml",
        "--pose",
        &pose,
        "--json",
        "s.json",
        "--picture",
        "s.png",
    ]);
    assert_eq!(r.code, 0, "{}", r.stderr);
    assert!(r.stdout.contains("occupied F1 (1 cell tolerance)"));
    let s: serde_json::Value =
        serde_json::from_slice(&std::fs::read(env.path().join("s.json")).unwrap()).unwrap();
    let f1 = s["score"]["occupied_tol1"]["f1"].as_f64().unwrap();
    let in_run = robot["map"]["occupied_tol1"]["f1"].as_f64().unwrap();
    assert!(
        (f1 - in_run).abs() < 1e-9,
        "{f1} vs {in_run} in the run's report"
    );
    assert!(f1 > 0.85, "{f1}");
    let img = image::open(env.path().join("s.png")).unwrap();
    // The 4 × 4 m truth at 0.01 m is 400 px wide, drawn at 1 px per cell, plus a legend strip.
    assert_eq!(img.width(), 400);
    assert!(img.height() > 400);

    let r = env.run(&[
        "score",
        map,
        "--truth",
        "sim/truth.yaml",
        "--align",
        "--json",
        "a.json",
    ]);
    assert_eq!(r.code, 0, "{}", r.stderr);
    let a: serde_json::Value =
        serde_json::from_slice(&std::fs::read(env.path().join("a.json")).unwrap()).unwrap();
    let found = a["map_in_truth"].as_array().unwrap();
    let dx = found[0].as_f64().unwrap() - p["x"].as_f64().unwrap();
    let dy = found[1].as_f64().unwrap() - p["y"].as_f64().unwrap();
    let dt = found[2].as_f64().unwrap() - p["theta"].as_f64().unwrap();
    assert!(
        dx.hypot(dy) < 0.06 && dt.abs() < 0.02,
        "align found {found:?}"
    );
}

#[test]
fn bad_input_exits_2_with_a_clear_message() {
    let env = TestEnv::new();
    run_arena(&env);
    let map = "sim/robots/robot_0/map.yaml";
    let cases: [(&[&str], &str); 6] = [
        (&["--max-cells", "1000"], "over the limit of 1000"),
        (&["--pose", "1,2"], "--pose"),
        (&["--pose", "a,b,c"], "--pose"),
        (&["--pose", "500,500,0"], "does not overlap"),
        (&["--pose", "1,1,NaN"], "--pose"),
        (&["--truth-is-missing"], "unexpected argument"),
    ];
    for (extra, expected) in cases {
        let mut args = vec!["score", map, "--truth", "sim/truth.yaml"];
        args.extend_from_slice(extra);
        let r = env.run(&args);
        assert_eq!(r.code, 2, "{extra:?}: {}", r.stderr);
        assert!(r.stderr.contains(expected), "{extra:?}: {}", r.stderr);
    }
    let r = env.run(&["score", "nothing.yaml", "--truth", "sim/truth.yaml"]);
    assert_eq!(r.code, 2);
    assert!(r.stderr.contains("nothing.yaml"));
    let r = env.run(&[
        "score",
        map,
        "--truth",
        "sim/truth.yaml",
        "--pose",
        "0,0,0",
        "--align",
    ]);
    assert_eq!(r.code, 2, "--pose with --align: {}", r.stderr);
}
