//! The merge engine end to end: known transforms recovered from views cut out of maps (any
//! rotation, different resolutions, a curved non-Manhattan world), pairs of different places
//! refused, a chain of three maps, `mrmap merge`'s exit codes and errors, and the harness
//! command's report.

mod testenv;

use mrmap::grid::{MapServerMap, OccupancyGrid};
use mrmap::merge::align::{PreparedMaps, align_near_prepared, align_prepared, cell_sizes};
use mrmap::merge::evaluation::{cut_view, map_from_image, visible_walls};
use mrmap::merge::{AlignOptions, AlignStatus, align, align::align_near};
use mrmap::pose::{Pose2, angle_distance, pose, xy_theta};
use rand::SeedableRng;
use std::path::Path;
use testenv::TestEnv;

fn classroom() -> OccupancyGrid {
    visible_walls(&mrmap::world::designs::classroom().to_map().to_occupancy())
}

fn cave() -> Option<OccupancyGrid> {
    let p = Path::new(env!("CARGO_MANIFEST_DIR")).join("../shared/data/maps/cave.png");
    map_from_image(&p, 16.0 / 500.0).ok()
}

/// Views of `source` with frames `fa`, `fb` (in the source's frame), and the answer.
fn pair(
    source: &OccupancyGrid,
    fa: Pose2,
    fb: Pose2,
    size: (f64, f64),
    res_a: f64,
    res_b: f64,
    seed: u64,
) -> (OccupancyGrid, OccupancyGrid, Pose2) {
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    let a = cut_view(source, &fa, size, res_a, &mut rng);
    let b = cut_view(source, &fb, size, res_b, &mut rng);
    (a, b, fa.inverse() * fb)
}

fn assert_recovered(a: &OccupancyGrid, b: &OccupancyGrid, truth: &Pose2, what: &str) {
    let al = align(a, b, &AlignOptions::default(), None);
    assert_eq!(al.status, AlignStatus::Aligned, "{what}: {}", al.reason);
    let (x, y, t) = xy_theta(&al.transform().unwrap());
    let (tx, ty, tt) = xy_theta(truth);
    let cell = a.geometry().resolution().max(b.geometry().resolution());
    let rot = angle_distance(t, tt).to_degrees();
    let trans = (x - tx).hypot(y - ty);
    assert!(rot <= 1.0, "{what}: rotation off by {rot:.2}°");
    assert!(
        trans <= 3.0 * cell,
        "{what}: translation off by {trans:.3} m"
    );
}

#[test]
fn known_transforms_are_recovered_at_quarter_and_half_turns_and_between() {
    let room = classroom();
    // Views of 8 × 6 m; the second turned by 90°, 180° and an odd angle, 2–3 m away.
    for (k, theta) in [90f64, 180.0, -137.0, 23.0].iter().enumerate() {
        let fa = pose(1.0, 0.8, 0.0);
        let fb = pose(4.0 + 0.3 * k as f64, 1.5, theta.to_radians()) * pose(-4.0, -3.0, 0.0);
        let (a, b, truth) = pair(&room, fa, fb, (8.0, 6.0), 0.04, 0.04, k as u64);
        assert_recovered(&a, &b, &truth, &format!("classroom at {theta}°"));
    }
}

#[test]
fn maps_of_different_resolutions_align() {
    let room = classroom();
    // The whole room at 0.04 m, and most of it at 0.08 m, turned.
    let fa = pose(-0.2, -0.2, 0.0);
    let fb = pose(6.5, 4.5, 2.0) * pose(-5.5, -4.0, 0.0);
    let (a, b, truth) = pair(&room, fa, fb, (13.4, 9.4), 0.04, 0.04, 7);
    let (_, b2, _) = pair(&room, fa, fb, (11.0, 8.0), 0.04, 0.08, 8);
    assert_recovered(&a, &b, &truth, "0.04 m with 0.04 m");
    assert_recovered(&a, &b2, &truth, "0.04 m with 0.08 m");
    if let Some(cave) = cave() {
        let fa = pose(2.0, 2.0, 0.0);
        let fb = pose(8.0, 7.0, -2.5) * pose(-4.0, -4.0, 0.0);
        for (res_a, res_b) in [(0.05, 0.1), (0.1, 0.05)] {
            let (a, b, truth) = pair(&cave, fa, fb, (9.0, 9.0), res_a, res_b, 9);
            assert_recovered(&a, &b, &truth, &format!("cave, {res_a} m with {res_b} m"));
        }
    }
}

#[test]
fn a_curved_non_manhattan_world_aligns() {
    let Some(cave) = cave() else {
        eprintln!("shared data missing: skipped");
        return;
    };
    for (k, theta) in [40f64, -110.0, 165.0].iter().enumerate() {
        let fa = pose(2.0, 2.0, 0.3);
        let fb = pose(7.0 + k as f64, 8.0, theta.to_radians()) * pose(-4.0, -4.0, 0.0);
        let (a, b, truth) = pair(&cave, fa, fb, (8.0, 8.0), 0.05, 0.05, 10 + k as u64);
        assert_recovered(&a, &b, &truth, &format!("cave at {theta}°"));
    }
}

#[test]
fn different_places_are_refused() {
    let Some(cave) = cave() else {
        return;
    };
    let room = classroom();
    for k in 0..4 {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(100 + k);
        let a = cut_view(&room, &pose(1.0, 1.0, 0.0), (8.0, 6.0), 0.04, &mut rng);
        let b = cut_view(
            &cave,
            &pose(3.0 + k as f64, 4.0, 0.7 * k as f64),
            (8.0, 6.0),
            0.04 * (1 + k % 2) as f64,
            &mut rng,
        );
        let al = align(&a, &b, &AlignOptions::default(), None);
        assert_ne!(
            al.status,
            AlignStatus::Aligned,
            "case {k}: {:?}",
            al.hypotheses.first()
        );
    }
}

fn save(env: &TestEnv, name: &str, grid: &OccupancyGrid) -> String {
    let path = env.path().join(name);
    MapServerMap::from_occupancy(grid)
        .save(&path, None)
        .unwrap();
    name.to_string()
}

/// 9 × 9 m views of `source` at 0.05 m with frames `frames`, saved as `m0.yaml`, `m1.yaml`, …
fn save_views(env: &TestEnv, source: &OccupancyGrid, frames: &[Pose2], seed: u64) -> Vec<String> {
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    frames
        .iter()
        .enumerate()
        .map(|(i, frame)| {
            let v = cut_view(source, frame, (9.0, 9.0), 0.05, &mut rng);
            save(env, &format!("m{i}.yaml"), &v)
        })
        .collect()
}

#[test]
fn a_chain_of_three_maps_merges_in_the_first_maps_frame() {
    let Some(cave) = cave() else {
        return;
    };
    let env = TestEnv::new();
    // Three 9 × 9 m views along the cave's diagonal; B overlaps both others.
    let frames = [
        pose(1.0, 1.0, 0.0),
        pose(7.0, 7.5, 1.2) * pose(-4.5, -4.5, 0.0),
        pose(11.5, 12.0, -2.0) * pose(-4.5, -4.5, 0.0),
    ];
    let names = save_views(&env, &cave, &frames, 5);
    let r = env.run(&[
        "merge",
        &names[0],
        &names[1],
        &names[2],
        "--out",
        "out/merged.yaml",
        "--json",
        "out/report.json",
        "--resolution",
        "0.02",
    ]);
    assert_eq!(r.code, 0, "{}{}", r.stdout, r.stderr);
    let report: serde_json::Value =
        serde_json::from_slice(&std::fs::read(env.path().join("out/report.json")).unwrap())
            .unwrap();
    let t = &report["transforms"];
    assert_eq!(t[0]["x"].as_f64(), Some(0.0));
    for i in 1..3 {
        assert_eq!(t[i]["merged"], true);
        let truth = frames[0].inverse() * frames[i];
        let (tx, ty, tt) = xy_theta(&truth);
        let (x, y, th) = (
            t[i]["x"].as_f64().unwrap(),
            t[i]["y"].as_f64().unwrap(),
            t[i]["theta"].as_f64().unwrap(),
        );
        // Three cells for a pair; a chained map also inherits the first pair's rotation error
        // over its ~17 m lever arm.
        let tolerance = if i == 1 { 0.15 } else { 0.3 };
        assert!(
            (x - tx).hypot(y - ty) < tolerance,
            "map {i}: ({x}, {y}) vs ({tx}, {ty})"
        );
        assert!(
            angle_distance(th, tt) < if i == 1 { 1f64 } else { 2.0 }.to_radians(),
            "map {i}: θ {th} vs {tt}"
        );
        assert!(t[i]["acceptance"].as_f64().unwrap() > 0.9);
        assert!(t[i]["overlap_cells"].as_u64().unwrap() > 1000);
    }
    // Where A and C could not be aligned directly, C joined through B.
    let direct = report["pairs"]
        .as_array()
        .unwrap()
        .iter()
        .find(|p| p["a"] == 0 && p["b"] == 2)
        .unwrap();
    if direct["status"] != "aligned" {
        assert_eq!(t[2]["joined_via"], 1);
    }
    let merged = MapServerMap::load(&env.path().join("out/merged.yaml")).unwrap();
    assert_eq!(merged.geometry.resolution(), 0.02);
}

/// The rotations' global searches and the candidates' refinements run on the machine's cores:
/// what a merge finds must not depend on how many threads ran them or which finished first.
#[test]
fn a_merge_finds_the_same_on_one_thread_and_on_several() {
    let Some(cave) = cave() else {
        return;
    };
    let env = TestEnv::new();
    let frames = [
        pose(1.5, 1.0, 0.3),
        pose(7.0, 7.5, 2.1) * pose(-4.5, -4.5, 0.0),
        pose(9.0, 3.0, -1.0) * pose(-4.5, -4.5, 0.0),
    ];
    let names = save_views(&env, &cave, &frames, 11);
    let mut reports = Vec::new();
    for threads in ["1", "4"] {
        let (out, json) = (
            format!("{threads}/merged.yaml"),
            format!("{threads}/report.json"),
        );
        let r = env.run_with(
            &[
                "merge", &names[0], &names[1], &names[2], "--out", &out, "--json", &json,
            ],
            &[("MRMAP_THREADS", threads)],
        );
        assert!(r.code == 0 || r.code == 3, "{}{}", r.stdout, r.stderr);
        let mut report: serde_json::Value =
            serde_json::from_slice(&std::fs::read(env.path().join(&json)).unwrap()).unwrap();
        // Timings aside, everything is compared.
        for pair in report["pairs"].as_array_mut().unwrap() {
            pair.as_object_mut().unwrap().remove("millis");
        }
        report.as_object_mut().unwrap().remove("output");
        let image = std::fs::read(env.path().join(format!("{threads}/merged.pgm"))).unwrap();
        reports.push((report, image));
    }
    let aligned = reports[0].0["pairs"]
        .as_array()
        .unwrap()
        .iter()
        .filter(|p| p["status"] == "aligned")
        .count();
    assert!(
        aligned >= 2,
        "too few pairs aligned to compare: {}",
        reports[0].0
    );
    assert_eq!(reports[0].0, reports[1].0, "the reports differ");
    assert!(reports[0].1 == reports[1].1, "the merged maps differ");
}

#[test]
fn an_unrelated_map_gives_exit_code_3_and_the_rest_is_still_merged() {
    let Some(cave) = cave() else {
        return;
    };
    let env = TestEnv::new();
    let room = classroom();
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(9);
    let a = cut_view(&cave, &pose(1.0, 1.0, 0.0), (9.0, 9.0), 0.05, &mut rng);
    let fb = pose(8.0, 6.0, 0.4) * pose(-4.5, -4.5, 0.0);
    let b = cut_view(&cave, &fb, (9.0, 9.0), 0.05, &mut rng);
    let c = cut_view(&room, &pose(3.0, 1.0, 0.0), (8.0, 7.0), 0.05, &mut rng);
    let names = [
        save(&env, "a.yaml", &a),
        save(&env, "b.yaml", &b),
        save(&env, "c.yaml", &c),
    ];
    let r = env.run(&[
        "merge", &names[0], &names[1], &names[2], "--out", "m.yaml", "--json", "r.json",
    ]);
    assert_eq!(r.code, 3, "{}{}", r.stdout, r.stderr);
    let report: serde_json::Value =
        serde_json::from_slice(&std::fs::read(env.path().join("r.json")).unwrap()).unwrap();
    assert_eq!(report["transforms"][1]["merged"], true);
    assert_eq!(report["transforms"][2]["merged"], false);
    assert!(
        report["transforms"][2]["reason"]
            .as_str()
            .unwrap()
            .contains("no chain")
    );
    assert!(env.path().join("m.yaml").exists() && env.path().join("m.pgm").exists());
}

#[test]
fn bad_inputs_name_the_file_exit_2_and_write_nothing() {
    let env = TestEnv::new();
    let room = classroom();
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(1);
    let good = save(
        &env,
        "good.yaml",
        &cut_view(&room, &pose(0.5, 0.5, 0.0), (6.0, 6.0), 0.05, &mut rng),
    );
    let g = mrmap::grid::GridGeometry::new(0.05, Pose2::identity(), 40, 40).unwrap();
    let free = vec![mrmap::grid::CellState::Free; g.len()];
    save(&env, "nowalls.yaml", &OccupancyGrid::from_states(g, &free));
    save(&env, "unknown.yaml", &OccupancyGrid::new(g));
    let tiny = mrmap::grid::GridGeometry::new(0.05, Pose2::identity(), 4, 4).unwrap();
    save(&env, "tiny.yaml", &OccupancyGrid::new(tiny));
    env.write("nokey.yaml", "image: good.pgm\norigin: [0, 0, 0]\n");
    env.write(
        "noimage.yaml",
        "image: missing.pgm\nresolution: 0.05\norigin: [0, 0, 0]\n",
    );
    env.write(
        "notimage.yaml",
        "image: junk.pgm\nresolution: 0.05\norigin: [0, 0, 0]\n",
    );
    env.write("junk.pgm", "this is not an image");
    env.write(
        "nan.yaml",
        "image: good.pgm\nresolution: 0.05\norigin: [.nan, 0, 0]\n",
    );
    let cases = [
        ("nowalls.yaml", "no occupied cell"),
        ("unknown.yaml", "unknown"),
        ("tiny.yaml", "too small"),
        ("nokey.yaml", "resolution"),
        ("noimage.yaml", "missing.pgm"),
        ("notimage.yaml", "junk.pgm"),
        ("nan.yaml", "origin"),
        ("absent.yaml", "absent.yaml"),
    ];
    for (file, expected) in cases {
        let r = env.run(&[
            "merge", &good, file, "--out", "o/m.yaml", "--json", "o/r.json",
        ]);
        assert_eq!(r.code, 2, "{file}: {}", r.stderr);
        assert!(r.stderr.contains(expected), "{file}: {}", r.stderr);
        assert!(!env.path().join("o").exists(), "{file}: output written");
    }
    let r = env.run(&["merge", &good, "--out", "o/m.yaml"]);
    assert_eq!(r.code, 2, "one map is not a merge: {}", r.stderr);
    let bad_flags = [
        ("--max-cells", "100", "over the limit"),
        ("--resolution", "0.00001", "coarser"),
        ("--ambiguity-ratio", "nan", "--ambiguity-ratio"),
        ("--ambiguity-ratio", "0", "--ambiguity-ratio"),
        ("--ambiguity-ratio", "1.5", "--ambiguity-ratio"),
        ("--ambiguity-ratio", "inf", "--ambiguity-ratio"),
    ];
    for (flag, value, expected) in bad_flags {
        let r = env.run(&["merge", &good, &good, "--out", "o/m.yaml", flag, value]);
        assert_eq!(r.code, 2, "{flag} {value}: {}", r.stderr);
        assert!(r.stderr.contains(expected), "{flag} {value}: {}", r.stderr);
    }
    assert!(!env.path().join("o").exists());
}

#[test]
fn the_harness_refuses_every_pair_of_different_places_and_merges_most_overlapping_ones() {
    use mrmap::merge::evaluation::{Outcome, cases, run_case, standard_sources};
    let data = Path::new(env!("CARGO_MANIFEST_DIR")).join("../shared/data/maps");
    let sources: Vec<_> = standard_sources(data.is_dir().then_some(data.as_path()))
        .into_iter()
        .filter(|s| ["classroom", "cave", "autolab", "willow"].contains(&s.name.as_str()))
        .collect();
    if sources.len() < 4 {
        eprintln!("shared data missing: skipped");
        return;
    }
    let all = cases(&sources, 1, 3, 42);
    let results: Vec<_> = all
        .iter()
        .map(|c| run_case(c, &AlignOptions::default()))
        .collect();
    let different: Vec<_> = results
        .iter()
        .filter(|r| r.band == "different places")
        .collect();
    assert!(different.len() >= 3);
    for r in &different {
        assert_eq!(r.outcome, Outcome::Refused, "{}: {:?}", r.label, r.best);
    }
    let wide: Vec<_> = results
        .iter()
        .filter(|r| r.band == "60-80%" || r.band == "80-90%")
        .collect();
    let ok = wide
        .iter()
        .filter(|r| r.outcome == Outcome::Success)
        .count();
    assert!(
        ok * 10 >= wide.len() * 6,
        "{ok} of {} at ≥ 60 % overlap",
        wide.len()
    );
}

#[test]
fn a_real_slam_map_seen_at_twice_its_cells_aligns_across_a_small_overlap() {
    // Willow Garage's map (gmapping, 0.1 m): views of 20 × 20 m overlapping by 20–40 %, the
    // second at 0.2 m. The global search's cells must stay fine enough to resolve doors.
    use mrmap::merge::evaluation::{Outcome, overlapping_case, run_case, standard_sources};
    let data = Path::new(env!("CARGO_MANIFEST_DIR")).join("../shared/data/maps");
    let Some(willow) = standard_sources(data.is_dir().then_some(data.as_path()))
        .into_iter()
        .find(|s| s.name == "willow")
    else {
        eprintln!("shared data missing: skipped");
        return;
    };
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(77);
    let results: Vec<_> = (0..12)
        .filter_map(|_| overlapping_case(&willow, (0.2, 0.4), 2.0, &mut rng))
        .map(|c| run_case(&c, &AlignOptions::default()))
        .collect();
    assert_eq!(results.len(), 12);
    let count = |o: Outcome| results.iter().filter(|r| r.outcome == o).count();
    assert_eq!(count(Outcome::WrongMerge), 0, "{results:#?}");
    // The harness measured 20 of 25 such pairs (seeds 9–12); with 0.5 m search cells, 2.
    assert!(
        count(Outcome::Success) >= 7,
        "{} of 12 merged within 1° and 3 cells",
        count(Outcome::Success)
    );
}

/// A row of identical square rooms joined by a corridor (walls occupied, the rest free).
fn identical_rooms(rooms: usize) -> OccupancyGrid {
    use mrmap::grid::{CellState, GridGeometry};
    let res = 0.05;
    let (w, h) = (rooms * 80 + 1, 121);
    let g = GridGeometry::new(res, pose(0.0, 0.0, 0.0), w, h).unwrap();
    let states: Vec<CellState> = (0..g.len())
        .map(|i| {
            let (c, r) = g.col_row(i);
            let outer = c == 0 || c == w - 1 || r == 0 || r == h - 1;
            // Room walls below the corridor (rows 0–80), each with a door at its middle.
            let partition = c % 80 == 0 && r <= 80;
            let corridor_wall = r == 80 && !(35..45).contains(&(c % 80));
            if outer || partition || corridor_wall {
                CellState::Occupied
            } else {
                CellState::Free
            }
        })
        .collect();
    visible_walls(&OccupancyGrid::from_states(g, &states))
}

#[test]
fn the_harness_tells_an_answer_no_map_can_prefer_from_one_the_aligner_missed() {
    use mrmap::merge::evaluation::{Case, CaseResult, Outcome, run_case};
    let judge = |a, b, truth| -> CaseResult {
        let case = Case {
            a,
            b,
            truth: Some(truth),
            overlap: 0.5,
            label: "test".into(),
        };
        run_case(&case, &AlignOptions::default())
    };
    let world = identical_rooms(5);
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(5);
    // A sees three rooms and the corridor; B one room and its stretch of corridor, turned.
    let fa = pose(4.0, 0.0, 0.0);
    let fb = pose(8.0, 0.0, 0.0) * pose(0.0, 0.0, -0.6);
    let a = cut_view(&world, &fa, (12.1, 6.1), 0.05, &mut rng);
    let b = cut_view(&world, &fb, (4.1, 6.1), 0.05, &mut rng);
    let r = judge(a, b, fa.inverse() * fb);
    assert!(r.indistinguishable, "{r:#?}");
    assert_ne!(r.status, AlignStatus::Aligned, "{r:#?}");
    // A distinctive pair is not.
    let Some(cave) = cave() else {
        return;
    };
    let fa = pose(2.0, 2.0, 0.3);
    let fb = pose(7.0, 8.0, 1.0) * pose(-4.0, -4.0, 0.0);
    let (a, b, truth) = pair(&cave, fa, fb, (8.0, 8.0), 0.05, 0.05, 3);
    let r = judge(a, b, truth);
    assert!(!r.indistinguishable, "{r:#?}");
    assert_eq!(r.outcome, Outcome::Success);
}

#[test]
fn hints_seed_the_search_but_are_verified_like_any_candidate() {
    let Some(cave) = cave() else {
        return;
    };
    let env = TestEnv::new();
    let room = classroom();
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(12);
    let fa = pose(1.0, 1.0, 0.0);
    let fb = pose(8.0, 6.0, 0.4) * pose(-4.5, -4.5, 0.0);
    let a = cut_view(&cave, &fa, (9.0, 9.0), 0.05, &mut rng);
    let b = cut_view(&cave, &fb, (9.0, 9.0), 0.05, &mut rng);
    let c = cut_view(&room, &pose(3.0, 1.0, 0.0), (8.0, 7.0), 0.05, &mut rng);
    let names = [
        save(&env, "a.yaml", &a),
        save(&env, "b.yaml", &b),
        save(&env, "c.yaml", &c),
    ];
    let (tx, ty, tt) = xy_theta(&(fa.inverse() * fb));
    let good = format!("0,1,{:.2},{:.2},{:.3}", tx + 0.3, ty - 0.2, tt + 0.05);
    // A hint that the room view sits right on the cave view: verified, and refused.
    let r = env.run(&[
        "merge",
        &names[0],
        &names[1],
        &names[2],
        "--out",
        "m.yaml",
        "--json",
        "r.json",
        "--hint",
        &good,
        "--hint",
        "0,2,0.5,0.5,0",
    ]);
    assert_eq!(r.code, 3, "{}{}", r.stdout, r.stderr);
    let report: serde_json::Value =
        serde_json::from_slice(&std::fs::read(env.path().join("r.json")).unwrap()).unwrap();
    let t = &report["transforms"];
    assert_eq!(t[2]["merged"], false);
    assert_eq!(t[1]["merged"], true);
    let (x, y) = (t[1]["x"].as_f64().unwrap(), t[1]["y"].as_f64().unwrap());
    assert!((x - tx).hypot(y - ty) < 0.15, "({x}, {y}) vs ({tx}, {ty})");
    for bad in [
        "0,1,1,2",
        "0,0,0,0,0",
        "0,7,0,0,0",
        "a,1,0,0,0",
        "0,1,0,0,nan",
    ] {
        let r = env.run(&[
            "merge", &names[0], &names[1], "--out", "x.yaml", "--hint", bad,
        ]);
        assert_eq!(r.code, 2, "{bad}: {}", r.stderr);
        assert!(r.stderr.contains("--hint"), "{bad}: {}", r.stderr);
        assert!(!env.path().join("x.yaml").exists());
    }
}

/// A map at 0.05 m over [x0, x1] × [y0, y1] (m, world frame), each cell's state given by `state`
/// at its centre.
fn drawn(
    (x0, x1): (f64, f64),
    (y0, y1): (f64, f64),
    state: impl Fn(f64, f64) -> mrmap::grid::CellState,
) -> OccupancyGrid {
    use mrmap::grid::GridGeometry;
    let res = 0.05;
    let cells = |m: f64| (m / res).round() as usize;
    let g = GridGeometry::new(res, pose(x0, y0, 0.0), cells(x1 - x0), cells(y1 - y0)).unwrap();
    let states: Vec<_> = (0..g.len())
        .map(|i| {
            let (c, r) = g.col_row(i);
            let p = g.cell_center(c, r);
            state(p.x, p.y)
        })
        .collect();
    OccupancyGrid::from_states(g, &states)
}

#[test]
fn walls_that_all_run_one_way_do_not_hold_a_slide_along_them() {
    use mrmap::grid::CellState::{Free, Occupied, Unknown};
    use mrmap::merge::align::align_near;
    let near = |v: f64, at: f64| (v - at).abs() < 0.03;
    // A saw 8 × 5 m of open floor along one straight wall. B saw a room 10 m wide whose floor is
    // that wall and whose side walls, raised off the floor, stand beyond A's view. B may slide a
    // metre either way along the wall: nothing either map saw holds it.
    let across = |x: f64, y: f64, with: bool| with && near(x, 4.0) && (0.0..2.0).contains(&y);
    let a_view = |with_across: bool| {
        drawn((0.0, 8.0), (0.0, 5.0), move |x, y| {
            if near(y, 0.025) || across(x, y, with_across) {
                Occupied
            } else {
                Free
            }
        })
    };
    let b_view = |with_across: bool| {
        drawn((-1.2, 9.2), (-0.5, 3.5), move |x, y| {
            let room = (-1.0..=9.0).contains(&x) && (0.0..3.0).contains(&y);
            let sides = (near(x, -1.0) || near(x, 9.0)) && (0.6..3.0).contains(&y);
            if room && near(y, 0.025) || sides || across(x, y, with_across) {
                Occupied
            } else if room {
                Free
            } else {
                Unknown
            }
        })
    };
    let identity = pose(0.0, 0.0, 0.0);
    let (a, b) = (a_view(false), b_view(false));
    // Re-estimated from the answer (a pair merged before), the wall alone passes every other
    // test: 8 m of it matched, nothing contradicting.
    let unchecked = AlignOptions {
        min_constraint_m: 0.0,
        ..AlignOptions::default()
    };
    let al = align_near(&a, &b, &unchecked, &identity);
    assert_eq!(al.status, AlignStatus::Aligned, "{}", al.reason);
    let best = &al.hypotheses[0];
    assert!(
        best.matched_wall_m > 7.0 && best.constraint_m < 0.3,
        "{best:?}"
    );
    assert!(best.contradicting_wall_m == 0.0, "{best:?}");
    for al in [
        align_near(&a, &b, &AlignOptions::default(), &identity),
        align(&a, &b, &AlignOptions::default(), None),
    ] {
        assert_eq!(
            al.status,
            AlignStatus::Rejected,
            "{:?}",
            al.hypotheses.first()
        );
    }
    // A wall across the first, seen by both, holds the slide.
    let (a, b) = (a_view(true), b_view(true));
    assert_recovered(&a, &b, &identity, "with a wall across");
}

#[test]
fn a_transform_known_from_elsewhere_is_refined_onto_the_walls_and_judged() {
    use mrmap::merge::align::refine_at;
    let Some(cave) = cave() else {
        return;
    };
    let fa = pose(2.0, 2.0, 0.3);
    let fb = pose(7.0, 8.0, 1.0) * pose(-4.0, -4.0, 0.0);
    let (a, b, truth) = pair(&cave, fa, fb, (8.0, 8.0), 0.05, 0.05, 3);
    let (tx, ty, tt) = xy_theta(&truth);
    for (dx, dy, dth) in [(0.0, 0.0, 0.0), (0.06, -0.04, 0.6), (-0.05, 0.05, -0.5)] {
        let guess = truth * pose(dx, dy, f64::to_radians(dth));
        let h = refine_at(&a, &b, &AlignOptions::default(), &guess).unwrap();
        assert!(h.valid, "from {dx}, {dy}, {dth}°: {h:?}");
        let rot = angle_distance(h.theta, tt).to_degrees();
        let trans = (h.x - tx).hypot(h.y - ty);
        assert!(
            rot < 0.3 && trans < 0.05,
            "from {dx}, {dy}, {dth}°: {rot:.2}°, {trans:.3} m"
        );
    }
    // Half a metre off is outside the refinement's reach, and the maps say so.
    let far = truth * pose(0.5, 0.0, 0.0);
    let h = refine_at(&a, &b, &AlignOptions::default(), &far).unwrap();
    assert!(!h.valid, "{h:?}");
}

#[test]
fn the_harness_command_reports_every_case_and_counts_imprecise_merges_apart() {
    let env = TestEnv::new();
    let data = Path::new(env!("CARGO_MANIFEST_DIR")).join("../shared/data/maps");
    let data = data.to_string_lossy().into_owned();
    let mut args = vec!["evaluate-merge", "--per-band", "1", "--different", "2"];
    args.extend(["--seed", "2", "--json", "eval.json"]);
    if Path::new(&data).is_dir() {
        args.extend(["--data", data.as_str()]);
    }
    let r = env.run(&args);
    assert_eq!(r.code, 0, "{}", r.stderr);
    let line = r
        .stdout
        .lines()
        .find(|l| l.contains(" cases, "))
        .unwrap_or_else(|| panic!("no summary line in {}", r.stdout));
    let numbers: Vec<usize> = line
        .split(|c: char| !c.is_ascii_digit())
        .filter_map(|w| w.parse().ok())
        .collect();
    let (cases, wrong, near) = (numbers[0], numbers[1], numbers[3]);
    let report: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(env.path().join("eval.json")).unwrap())
            .unwrap();
    let all = report["cases"].as_array().unwrap();
    assert_eq!(all.len(), cases, "{line}");
    let outcome = |c: &serde_json::Value| c["outcome"].as_str().unwrap().to_string();
    assert_eq!(
        all.iter().filter(|c| outcome(c) == "wrong_merge").count(),
        wrong
    );
    let imprecise: Vec<_> = all.iter().filter(|c| c["near_miss"] == true).collect();
    assert_eq!(imprecise.len(), near, "{line}");
    for c in &all[..] {
        let merged_off = |deg: f64, cells: f64| {
            c["rotation_error_deg"].as_f64().is_some_and(|r| r <= deg)
                && c["translation_error_cells"]
                    .as_f64()
                    .is_some_and(|t| t <= cells)
        };
        let expected = outcome(c) == "wrong_merge" && merged_off(5.0, 10.0);
        assert_eq!(c["near_miss"] == true, expected, "{c}");
        if outcome(c) == "success" {
            assert!(merged_off(1.0, 3.0), "{c}");
        }
    }
    let bands: Vec<&str> = report["summary"]
        .as_array()
        .unwrap()
        .iter()
        .map(|b| b["band"].as_str().unwrap())
        .collect();
    assert!(bands.iter().any(|b| b.starts_with("20-40%")), "{bands:?}");
    assert!(bands.iter().any(|b| b.starts_with("different places")));

    let r = env.run(&["evaluate-merge", "--data", "no/such/folder"]);
    assert_eq!(r.code, 2, "{}", r.stderr);
    assert!(r.stderr.contains("no/such/folder"), "{}", r.stderr);
    let r = env.run(&["evaluate-merge", "--per-band", "0", "--different", "0"]);
    assert_eq!(r.code, 2, "{}", r.stderr);
    assert!(r.stderr.contains("no case to measure"), "{}", r.stderr);
    assert!(r.stdout.is_empty(), "{}", r.stdout);
}

/// A 12 × 8 m building of three rooms (walls at x = 4 and x = 8, a wall at y = 4 beyond x = 8,
/// doors in each) as `frame` sees it: occupied within 2.5 cm of a wall, free inside, unknown
/// where `sees` says it did not look. `bent` moves the walls beyond x = 6 by 15 cm (a map that
/// drifted there), `doubled` adds a copy of the x = 4 wall 15 cm in front of it (a wall seen
/// twice by a drifting robot).
fn building(
    frame: Pose2,
    sees: impl Fn(f64, f64) -> bool,
    bent: bool,
    doubled: bool,
) -> OccupancyGrid {
    building_with(frame, sees, bent, doubled, |_, _| false, THIN_WALL_M)
}

/// Half the width of [`building`]'s walls (m): a wall one cell of 5 cm thick.
const THIN_WALL_M: f64 = 0.026;

/// Rows of shelving across the south of [`building`]'s middle room, `half_m` each side of their
/// line (in the building's frame).
fn shelf_rows(x: f64, y: f64, half_m: f64) -> bool {
    [0.7, 1.3, 2.1, 2.8, 3.4]
        .iter()
        .any(|&y0| (y - y0).abs() < half_m)
        && (4.5..7.5).contains(&x)
}

/// [`building`] with the walls where `extra` says (in the building's frame) added: furniture
/// or a shut door that one map saw and the other did not; walls occupied within `half_wall_m`.
fn building_with(
    frame: Pose2,
    sees: impl Fn(f64, f64) -> bool,
    bent: bool,
    doubled: bool,
    extra: impl Fn(f64, f64) -> bool,
    half_wall_m: f64,
) -> OccupancyGrid {
    use mrmap::grid::CellState::{Free, Occupied, Unknown};
    let on = |v: f64, at: f64| (v - at).abs() < half_wall_m;
    let wall = |x: f64, y: f64| {
        let (x, y) = if bent && x > 6.0 {
            (x, y + 0.15)
        } else {
            (x, y)
        };
        let outer = (on(x, 0.0) || on(x, 12.0)) && (0.0..=8.0).contains(&y)
            || (on(y, 0.0) || on(y, 8.0)) && (0.0..=12.0).contains(&x);
        let first = on(x, 4.0) && !(5.0..6.0).contains(&y);
        let second = on(x, 8.0) && (3.0..=8.0).contains(&y) && !(6.0..7.0).contains(&y);
        let third = on(y, 4.0) && (8.0..=12.0).contains(&x) && !(9.5..10.5).contains(&x);
        let copy = doubled && on(x, 3.85) && (0.5..4.5).contains(&y);
        outer || first || second || third || copy || extra(x, y)
    };
    drawn((-1.0, 9.0), (-1.0, 9.0), |x, y| {
        let w = frame * nalgebra::Point2::new(x, y);
        if !(sees(w.x, w.y) && (-0.1..=12.1).contains(&w.x) && (-0.1..=8.1).contains(&w.y)) {
            Unknown
        } else if wall(w.x, w.y) {
            Occupied
        } else {
            Free
        }
    })
}

#[test]
fn a_doubled_wall_and_a_bend_do_not_veto_a_right_transform() {
    use mrmap::merge::align::axis_aligned;
    use mrmap::merge::verify::{DriftTolerance, Verifier};
    // A saw the west rooms, B (turned, shifted) the east ones, each its own way: B bent beyond
    // x = 6, or saw the wall at x = 4 twice, or both.
    let fa = pose(-0.5, 0.0, 0.0);
    let fb = pose(3.0, 0.5, 0.0) * pose(0.0, 0.0, 0.4) * pose(0.0, -1.0, 0.0);
    for (bent, doubled) in [(true, false), (false, true), (true, true)] {
        let a = building(fa, |x, _| x < 10.5, false, false);
        let b = building(fb, |x, _| x > 3.0, bent, doubled);
        let truth = fa.inverse() * fb;
        let what = format!("bent {bent}, doubled {doubled}");
        let (a5, b5) = (axis_aligned(&a, 0.05), axis_aligned(&b, 0.05));
        let contradicting = |drift: DriftTolerance| {
            Verifier::with_tolerance(&a5, &b5, drift)
                .drift_tolerant_evidence(&truth)
                .contradicting_wall_m()
        };
        // Counted rigidly, the bent walls and the copy stand in the other map's free space:
        // more than a tenth of the shared wall, which would sink the net score.
        let rigid = Verifier::with_tolerance(&a5, &b5, DriftTolerance::RIGID).evidence(&truth);
        assert!(
            rigid.contradicting_wall_m() > 0.1 * rigid.matched_wall_m(),
            "{what}: {rigid:?}"
        );
        let tolerant = contradicting(DriftTolerance::default());
        assert!(
            tolerant < 0.25 * rigid.contradicting_wall_m(),
            "{what}: {tolerant} m of {}",
            rigid.contradicting_wall_m()
        );
        // Each kind is excused by its own rule: the bend by the tiles' shifts, the copy by the
        // matched wall beside it.
        let without = DriftTolerance {
            shift_m: if bent {
                0.0
            } else {
                DriftTolerance::default().shift_m
            },
            doubled_m: if doubled {
                0.0
            } else {
                DriftTolerance::default().doubled_m
            },
            ..DriftTolerance::default()
        };
        assert!(
            contradicting(without) > 2.0 * tolerant.max(0.1),
            "{what}: {} m without the rule, {tolerant} m with it",
            contradicting(without)
        );
        assert_recovered(&a, &b, &truth, &what);
    }
}

#[test]
fn an_alias_in_a_lattice_of_identical_rooms_is_still_refused_with_drift_tolerance() {
    let world = identical_rooms(5);
    for seed in 0..4 {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
        // B: one room and its stretch of corridor, turned; A: three rooms. Four more rooms fit B
        // as well as its own, each within any tile's shift of the lattice.
        let fa = pose(4.0 * seed as f64 / 4.0, 0.0, 0.0);
        let fb = pose(8.0, 0.0, 0.0) * pose(0.0, 0.0, -0.6 + 0.4 * seed as f64);
        let a = cut_view(&world, &fa, (12.1, 6.1), 0.05, &mut rng);
        let b = cut_view(&world, &fb, (4.1, 6.1), 0.05, &mut rng);
        let al = align(&a, &b, &AlignOptions::default(), None);
        assert_ne!(
            al.status,
            AlignStatus::Aligned,
            "seed {seed}: {}",
            al.reason
        );
    }
}

/// What one map holds and the other contradicts, confined to one corner, vetoes that corner and
/// not the transform; the same contradictions spread through the overlap still refuse it.
#[test]
fn contradictions_confined_to_one_region_do_not_veto_a_right_transform() {
    let fa = pose(-0.5, 0.0, 0.0);
    let fb = pose(3.0, 0.5, 0.0) * pose(0.0, 0.0, 0.4) * pose(0.0, -1.0, 0.0);
    let truth = fa.inverse() * fb;
    let a = building(fa, |x, _| x < 10.5, false, false);
    let on = |v: f64, at: f64| (v - at).abs() < 0.026;
    // B saw 4 m of shelving along one wall of the middle room, where A saw free floor.
    let confined = building_with(
        fb,
        |x, _| x > 3.0,
        false,
        false,
        |x, y| on(y, 7.4) && (3.5..7.5).contains(&x),
        THIN_WALL_M,
    );
    let al = align(&a, &confined, &AlignOptions::default(), None);
    assert_eq!(al.status, AlignStatus::Aligned, "{}", al.reason);
    let best = al.hypotheses[0];
    assert!(best.regional, "{best:?}");
    assert!(best.contradicting_wall_m >= 3.0, "{best:?}");
    assert_recovered(&a, &confined, &truth, "shelving in one room");
    // As much wall, in four pieces through every part of the overlap.
    let spread = building_with(
        fb,
        |x, _| x > 3.0,
        false,
        false,
        |x, y| {
            [(3.2, 1.0), (5.0, 6.0), (7.0, 2.0), (9.0, 6.0)]
                .iter()
                .any(|&(x0, y0)| on(y, y0) && (x0..x0 + 1.0).contains(&x))
        },
        THIN_WALL_M,
    );
    let al = align(&a, &spread, &AlignOptions::default(), None);
    assert_ne!(
        al.status,
        AlignStatus::Aligned,
        "{:?}",
        al.hypotheses.first()
    );
    // The answer itself, judged: refused once the contradictions are everywhere.
    let judged = |b: &OccupancyGrid| {
        mrmap::merge::align::refine_at(&a, b, &AlignOptions::default(), &truth).unwrap()
    };
    let (c, s) = (judged(&confined), judged(&spread));
    assert!(c.valid && c.regional, "{c:?}");
    assert!(!s.valid && !s.regional, "{s:?}");
    assert!(
        s.disputed_share > c.disputed_share,
        "{} vs {}",
        s.disputed_share,
        c.disputed_share
    );
}

/// One SLAM run draws every wall three cells thick, the other one: the cells beside each thin
/// wall disagree with the thin map's free space, cell for cell, as a wall in the open would,
/// though every wall matches within a cell. Counted as the walls are, they agree.
#[test]
fn walls_one_run_drew_thicker_do_not_veto_a_right_transform() {
    let fa = pose(-0.5, 0.0, 0.0);
    let fb = pose(3.0, 0.5, 0.0) * pose(0.0, 0.0, 0.4) * pose(0.0, -1.0, 0.0);
    let truth = fa.inverse() * fb;
    // Shelving in the middle room, as real buildings are cluttered: more wall per floor area.
    let shelves = |x: f64, y: f64, half: f64| {
        shelf_rows(x, y, half)
            || [5.2, 6.6].iter().any(|&x0| (x - x0).abs() < half) && (5.0..7.5).contains(&y)
    };
    let a = building_with(
        fa,
        |x, _| x < 7.0,
        false,
        false,
        |x, y| shelves(x, y, THIN_WALL_M),
        THIN_WALL_M,
    );
    let thick = building_with(
        fb,
        |x, _| x > 3.0,
        false,
        false,
        |x, y| shelves(x, y, 0.076),
        0.076,
    );
    let judged = mrmap::merge::align::refine_at(&a, &thick, &AlignOptions::default(), &truth)
        .expect("both maps have walls");
    let exact = mrmap::merge::verify::Verifier::new(&a, &thick).drift_tolerant_evidence(&truth);
    assert!(
        exact.agreement.acceptance() < AlignOptions::default().min_acceptance,
        "{exact:?}"
    );
    assert!(exact.acceptance_beside_walls() > 0.98, "{exact:?}");
    assert!(judged.valid && judged.beside_walls, "{judged:?}");
    assert!(judged.contradicting_wall_m < 1.0, "{judged:?}");
    assert_recovered(&a, &thick, &truth, "walls drawn thicker by one run");
}

/// One run draws every wall three cells thick and also saw shelving in one room where the other
/// saw free floor: the thick walls hold the exact acceptance under the bar, which a regional
/// verdict reads, and the shelving sinks the whole overlap's net wall, which a verdict with walls
/// beside walls reads; so neither freedom alone lets the right transform pass, and both at once
/// do. The same shelving spread through six rooms is still refused.
#[test]
fn thick_walls_and_a_disputed_corner_together_do_not_veto_a_right_transform() {
    let fa = pose(-0.5, 0.0, 0.0);
    let fb = pose(3.0, 0.5, 0.0) * pose(0.0, 0.0, 0.4) * pose(0.0, -1.0, 0.0);
    let truth = fa.inverse() * fb;
    const THICK_M: f64 = 0.076;
    let on = |v: f64, at: f64| (v - at).abs() < THICK_M;
    // Shelves in the south of the middle room, which both saw.
    let a = building_with(
        fa,
        |x, _| x < 10.5,
        false,
        false,
        |x, y| shelf_rows(x, y, THIN_WALL_M),
        THIN_WALL_M,
    );
    let thick_with = |extra: &dyn Fn(f64, f64) -> bool| {
        building_with(
            fb,
            |x, _| x > 3.0,
            false,
            false,
            |x, y| shelf_rows(x, y, THICK_M) || extra(x, y),
            THICK_M,
        )
    };
    // Two rows of shelving along the north wall that only B saw.
    let confined = thick_with(&|x, y| (on(y, 7.15) || on(y, 7.45)) && (4.2..6.3).contains(&x));
    let options = AlignOptions::default();
    let exact = mrmap::merge::verify::Verifier::new(&a, &confined).drift_tolerant_evidence(&truth);
    assert!(
        exact.agreement.acceptance() < options.min_acceptance,
        "{exact:?}"
    );
    assert!(
        exact.acceptance_beside_walls() > options.min_acceptance,
        "{exact:?}"
    );
    assert!(exact.net_wall_m() < 0.0, "{exact:?}");
    assert!(exact.disputed_share() < 0.2, "{exact:?}");
    let judged = |b: &OccupancyGrid| {
        mrmap::merge::align::refine_at(&a, b, &options, &truth).expect("both maps have walls")
    };
    let c = judged(&confined);
    assert!(c.valid && c.regional && c.beside_walls, "{c:?}");
    assert_recovered(
        &a,
        &confined,
        &truth,
        "thick walls and shelving in one room",
    );
    let spread = thick_with(&|x, y| {
        [
            (3.2, 1.7),
            (5.0, 6.0),
            (6.8, 4.5),
            (4.4, 7.3),
            (7.5, 1.0),
            (6.8, 7.3),
        ]
        .iter()
        .any(|&(x0, y0)| (on(y, y0) || on(y, y0 + 0.3)) && (x0..x0 + 0.9).contains(&x))
    });
    let s = judged(&spread);
    assert!(!s.valid, "{s:?}");
    assert!(s.disputed_share > c.disputed_share, "{s:?}");
    let al = align(&a, &spread, &options, None);
    assert_ne!(
        al.status,
        AlignStatus::Aligned,
        "{:?}",
        al.hypotheses.first()
    );
}

/// The synthetic harness's hospital pair of seed 11 (20–40 %, the second view at twice the
/// cells): the coarse field's optimum lay 2.4° off a start that passes rigidly, and with walls
/// beside walls counted as agreeing it passed too; the refinement must keep the stricter pass.
#[test]
fn a_far_optimum_that_passes_only_beside_walls_does_not_replace_a_start_that_passes_rigidly() {
    use mrmap::merge::evaluation::{Outcome, cases, run_case, standard_sources};
    let data = Path::new(env!("CARGO_MANIFEST_DIR")).join("../shared/data/maps");
    if !data.is_dir() {
        eprintln!("shared data missing: skipped");
        return;
    }
    // The harness's defaults: three pairs per source, band and scale, eight different places.
    let all = cases(&standard_sources(Some(&data)), 3, 8, 11);
    let case = &all[100];
    assert_eq!(case.label, "hospital");
    assert!((0.2..0.4).contains(&case.overlap), "{}", case.overlap);
    let result = run_case(case, &AlignOptions::default());
    assert_eq!(result.outcome, Outcome::Success, "{result:#?}");
}

/// Four views of the classroom, each prepared once and aligned with every other (and each pair
/// again near its answer, as the exchange re-estimates a valid pair), in both orders of the
/// pairs: the same verdicts and transforms, bit for bit, as each pair prepared on its own.
#[test]
fn maps_prepared_once_for_every_pair_align_as_maps_prepared_per_pair() {
    let room = classroom();
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(17);
    // 8 × 6 m views 2–3 m apart, turned as in the test of known transforms.
    let views: Vec<OccupancyGrid> = [
        pose(1.0, 0.8, 0.0),
        pose(4.3, 1.5, 90f64.to_radians()) * pose(-4.0, -3.0, 0.0),
        pose(4.6, 1.5, 180f64.to_radians()) * pose(-4.0, -3.0, 0.0),
        pose(3.9, 1.7, -137f64.to_radians()) * pose(-4.0, -3.0, 0.0),
    ]
    .iter()
    .map(|f| cut_view(&room, f, (8.0, 6.0), 0.04, &mut rng))
    .collect();
    let options = AlignOptions::default();
    let pairs: Vec<(usize, usize)> = (0..4)
        .flat_map(|a| (a + 1..4).map(move |b| (a, b)))
        .collect();
    let fresh: Vec<_> = pairs
        .iter()
        .map(|&(a, b)| {
            let al = align(&views[a], &views[b], &options, None);
            let near = al
                .transform()
                .map(|t| align_near(&views[a], &views[b], &options, &t));
            (al, near)
        })
        .collect();
    assert!(
        fresh
            .iter()
            .filter(|(al, _)| al.transform().is_some())
            .count()
            >= 3
    );
    for order in [pairs.clone(), pairs.iter().rev().copied().collect()] {
        let prepared = PreparedMaps::default();
        for (a, b) in order {
            let sizes = cell_sizes(&views[a], &views[b], &options);
            let (pa, pb) = (
                prepared.get(&views[a], a as u64, sizes),
                prepared.get(&views[b], b as u64, sizes),
            );
            let al = align_prepared(&pa, &pb, &options, None);
            let near = al
                .transform()
                .map(|t| align_near_prepared(&pa, &pb, &options, &t));
            let k = pairs.iter().position(|&p| p == (a, b)).unwrap();
            assert_eq!((&al, &near), (&fresh[k].0, &fresh[k].1), "pair {a}+{b}");
        }
    }
}
