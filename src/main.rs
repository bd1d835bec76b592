//! The `mrmap` binary: parses the command line, calls the library, maps errors to exit codes
//! (2 for bad input, 1 for anything else).

mod cli;

use clap::Parser;
use cli::{Cli, Command, EvaluateMergeArgs, MergeArgs, RunArgs, ScoreArgs, SlamArgs, ViewArgs};
use mrmap::evaluate::log_pieces::{PieceMap, RealCase};
use mrmap::replay::{ReplayOptions, ReplayReport, replay};
use mrmap::run::{Report, RunOptions, run};
use mrmap::scenario::{OdometryNoise, builtin};
use mrmap::score::{AbsoluteError, Consistency, ConsistencyOptions, RelativeError};
use mrmap::slam::SlamOptions;
use std::path::{Path, PathBuf};
use std::process::ExitCode;

fn main() -> ExitCode {
    set_signal_dispositions();
    // SAFETY: first thing in main, before any thread exists.
    unsafe { mrmap::memory::keep_freed_memory() };
    let cli = Cli::parse();
    match dispatch(cli) {
        Ok(code) => code,
        Err(err) => {
            eprintln!("mrmap: error: {err:#}");
            let bad_input = err
                .downcast_ref::<mrmap::Error>()
                .is_some_and(mrmap::Error::is_bad_input);
            ExitCode::from(if bad_input { 2 } else { 1 })
        }
    }
}

/// `mrmap run … | head` must end quietly when `head` closes the pipe, as Unix tools do, instead of
/// panicking in `println!` (Rust ignores SIGPIPE by default). A file-size limit (`ulimit -f`)
/// must fail the write that crosses it, so the run can say which file and clean up, instead of
/// the kernel killing the process there (SIGXFSZ's default).
fn set_signal_dispositions() {
    #[cfg(unix)]
    // SAFETY: called first thing in main, before any thread exists; SIG_DFL and SIG_IGN are
    // valid dispositions.
    unsafe {
        libc::signal(libc::SIGPIPE, libc::SIG_DFL);
        libc::signal(libc::SIGXFSZ, libc::SIG_IGN);
    }
}

fn dispatch(cli: Cli) -> anyhow::Result<ExitCode> {
    match cli.command {
        None => {
            eprintln!(
                "mrmap: running the built-in scenario `{}` into ./out (see `mrmap --help` for more)",
                builtin::DEFAULT
            );
            let scenario =
                builtin::builtin(builtin::DEFAULT).expect("default scenario is built in")?;
            let opts = RunOptions {
                out: PathBuf::from("out"),
                seed: None,
                duration: None,
                progress: true,
                bag: None,
                ros2: None,
            };
            print_run(&run(scenario, &opts)?, &opts.out);
            Ok(ExitCode::SUCCESS)
        }
        Some(Command::Run(args)) => run_command(args),
        Some(Command::View(args)) => view_command(args),
        Some(Command::Convert {
            world,
            out,
            sidecar,
        }) => {
            let (text, conversion) =
                mrmap::scenario::stage_world::scenario_text(&world, sidecar.as_deref(), &out)?;
            for line in conversion.lines(&world) {
                eprintln!("{line}");
            }
            mrmap::io::atomic::write_file_atomically(&out, text.as_bytes())?;
            println!("wrote {}", out.display());
            Ok(ExitCode::SUCCESS)
        }
        Some(Command::Slam(args)) => slam_command(args),
        Some(Command::Merge(args)) => merge_command(args),
        Some(Command::Score(args)) => score_command(args),
        Some(Command::EvaluateMerge(args)) => evaluate_merge_command(args),
        Some(Command::MergeNode(args)) => merge_node_command(args),
        Some(Command::Robot(args)) => robot_command(args),
    }
}

fn run_command(args: RunArgs) -> anyhow::Result<ExitCode> {
    let RunArgs {
        scenario,
        out,
        seed,
        duration,
        quiet,
        sidecar,
        bag,
        ros2,
        domain,
        pace,
        robot_process,
    } = args;
    let scenario = resolve_telling(&scenario, sidecar.as_deref())?;
    let opts = RunOptions {
        out,
        seed,
        duration,
        progress: !quiet,
        bag,
        ros2: ros2
            .then(|| {
                Ok::<_, mrmap::Error>(mrmap::run::LiveTopics {
                    domain: ros_domain(domain)?,
                    pace,
                })
            })
            .transpose()?,
    };
    if let (true, Some(live)) = (robot_process, opts.ros2) {
        let report = mrmap::run::robots_elsewhere::run(scenario, &opts, live)?;
        println!(
            "published {} s of {} ({} steps) on ROS 2 domain {} for {} robot process(es); wrote {}",
            report.sim_seconds,
            report.scenario,
            report.steps,
            live.domain,
            report.robots.len(),
            opts.out.display()
        );
        return Ok(ExitCode::SUCCESS);
    }
    print_run(&run(scenario, &opts)?, &opts.out);
    Ok(ExitCode::SUCCESS)
}

fn view_command(args: ViewArgs) -> anyhow::Result<ExitCode> {
    let ViewArgs {
        scenario,
        out,
        seed,
        speed,
        play,
        screenshot,
        at,
        global,
        max_cells,
        sidecar,
    } = args;
    let shot = screenshot.map(|path| (path, at));
    let scenario = resolve_telling(&scenario, sidecar.as_deref())?;
    let global = global.map(|path| (path, max_cells));
    view(scenario, out, seed, speed, play, shot, global)?;
    Ok(ExitCode::SUCCESS)
}

fn slam_command(args: SlamArgs) -> anyhow::Result<ExitCode> {
    let SlamArgs {
        log,
        scan,
        odom,
        tf,
        out,
        odom_noise,
        seed,
        resolution,
        robot,
        max_range,
        no_loop_closure,
        max_log_bytes,
        max_line_bytes,
    } = args;
    check_cell_size(resolution)?;
    if let Some(r) = max_range
        && !(r.is_finite() && r > 0.0)
    {
        return Err(mrmap::Error::bad_input(
            "--max-range",
            format!("must be a positive number of metres, found {r}"),
        )
        .into());
    }
    let opts = ReplayOptions {
        out,
        robot,
        odom_noise: odom_noise.as_deref().map(parse_noise).transpose()?,
        seed,
        slam: SlamOptions {
            resolution,
            loop_closure: if no_loop_closure {
                None
            } else {
                SlamOptions::for_logs().loop_closure
            },
            ..SlamOptions::for_logs()
        },
        max_range,
        limits: mrmap::io::limits::ReadLimits {
            max_bytes: max_log_bytes,
            max_line_bytes,
        },
        bag: mrmap::ros2::BagTopics {
            scan,
            odometry: match (odom, tf) {
                (Some(topic), _) => mrmap::ros2::OdometrySource::Topic(topic),
                (None, true) => mrmap::ros2::OdometrySource::Tf,
                (None, false) => mrmap::ros2::OdometrySource::Found,
            },
            robot: None,
        },
    };
    print_slam(&replay(&log, &opts)?, &opts.out);
    Ok(ExitCode::SUCCESS)
}

fn score_command(args: ScoreArgs) -> anyhow::Result<ExitCode> {
    let ScoreArgs {
        map,
        truth,
        pose,
        align,
        json,
        picture,
        max_cells,
    } = args;
    use mrmap::score::command::{Placement, parse_pose, score_files};
    let placement = match (pose, align) {
        (Some(p), false) => Placement::Pose(parse_pose(&p)?),
        (None, true) => Placement::Align,
        (None, false) => Placement::Pose(mrmap::pose::Pose2::identity()),
        (Some(_), true) => unreachable!("clap rejects --pose with --align"),
    };
    let r = score_files(
        &map,
        &truth,
        placement,
        max_cells,
        json.as_ref(),
        picture.as_ref(),
    )?;
    print_score(&r);
    Ok(ExitCode::SUCCESS)
}

fn evaluate_merge_command(args: EvaluateMergeArgs) -> anyhow::Result<ExitCode> {
    let EvaluateMergeArgs {
        per_band,
        different,
        seed,
        data,
        json,
        ambiguity_ratio,
        rigid,
        logs,
        floorplans,
        cases,
        robots,
        odom_noise,
        save_cases,
        picture,
    } = args;
    let options = mrmap::merge::command::align_options(ambiguity_ratio, rigid)?;
    let real = logs.is_some() || floorplans.is_some() || cases.is_some();
    if real && data.is_some() {
        return Err(mrmap::Error::bad_input(
            "--data",
            "not with --logs, --floorplans or --cases (the shared maps are for the synthetic harness)",
        )
        .into());
    }
    if !real && (odom_noise.is_some() || save_cases.is_some()) {
        return Err(mrmap::Error::bad_input(
            "--odom-noise, --save-cases",
            "only with --logs or --floorplans",
        )
        .into());
    }
    let noise = odom_noise.as_deref().map(parse_noise).transpose()?;
    if let Some(dir) = cases {
        let (pieces, cases) = mrmap::evaluate::saved_cases::load_cases(&dir)?;
        evaluate_pieces(&pieces, &cases, &options, json, None, picture.as_deref())?;
    } else if let Some(dir) = logs {
        let real = mrmap::evaluate::log_pieces::LogBenchmarkOptions {
            seed,
            odom_noise: noise.unwrap_or(mrmap::evaluate::log_pieces::DEFAULT_NOISE),
            different_per_log: different.min(8),
            align: options,
        };
        let (pieces, cases) = log_pieces_of(&dir, &real)?;
        evaluate_pieces(
            &pieces,
            &cases,
            &options,
            json,
            save_cases,
            picture.as_deref(),
        )?;
    } else if let Some(dir) = floorplans {
        if robots < 2 {
            return Err(mrmap::Error::bad_input(
                "--robots",
                format!("{robots}: at least two robots make a pair"),
            )
            .into());
        }
        let tours = mrmap::evaluate::floorplan_tours::FloorplanBenchmarkOptions {
            seed,
            robots,
            odom_noise: noise.unwrap_or_default(),
            different_per_plan: different.min(8),
            align: options,
        };
        let (pieces, cases) = floorplan_maps_of(&dir, &tours)?;
        evaluate_pieces(
            &pieces,
            &cases,
            &options,
            json,
            save_cases,
            picture.as_deref(),
        )?;
    } else {
        evaluate_merge(
            per_band,
            different,
            seed,
            data,
            json,
            picture.as_deref(),
            &options,
        )?
    }
    Ok(ExitCode::SUCCESS)
}

fn merge_command(args: MergeArgs) -> anyhow::Result<ExitCode> {
    let MergeArgs {
        maps,
        out,
        json,
        resolution,
        rule,
        max_cells,
        hint,
        ambiguity_ratio,
        rigid,
    } = args;
    use mrmap::merge::command::{MergeOptions, merge_files};
    let opts = MergeOptions {
        out,
        json,
        resolution,
        rule: rule.into(),
        max_cells,
        align: mrmap::merge::command::align_options(ambiguity_ratio, rigid)?,
        hints: hint
            .iter()
            .map(|h| mrmap::merge::command::parse_hint(h))
            .collect::<Result<_, _>>()?,
    };
    let report = merge_files(&maps, &opts)?;
    print_merge(&report);
    Ok(if report.all_merged() {
        ExitCode::SUCCESS
    } else {
        ExitCode::from(3)
    })
}

/// The DDS domain: the flag's, else ROS_DOMAIN_ID's, else 0.
fn ros_domain(flag: Option<u16>) -> mrmap::Result<u16> {
    match (flag, std::env::var("ROS_DOMAIN_ID")) {
        (Some(d), _) => Ok(d),
        (None, Ok(v)) => v.trim().parse().map_err(|_| {
            mrmap::Error::bad_input("ROS_DOMAIN_ID", format!("`{v}` is not a domain number"))
        }),
        (None, Err(_)) => Ok(0),
    }
}

#[cfg(feature = "ros2")]
fn merge_node_command(args: cli::MergeNodeArgs) -> anyhow::Result<ExitCode> {
    use mrmap::ros2::merge_node::{NodeOptions, run};
    let cli::MergeNodeArgs {
        robots,
        discover: _,
        rate,
        estimation_rate,
        discovery_rate,
        resolution,
        rule,
        domain,
        init_pose,
        max_cells,
        duration,
        ambiguity_ratio,
        out,
    } = args;
    let domain = ros_domain(domain)?;
    let mut initial_poses = std::collections::BTreeMap::new();
    for spec in &init_pose {
        let Some((robot, at)) = spec.split_once('=') else {
            return Err(mrmap::Error::bad_input(
                "--init-pose",
                format!("`{spec}`: expected ROBOT=x,y,theta"),
            )
            .into());
        };
        let at = mrmap::score::command::parse_pose(at)
            .map_err(|e| mrmap::Error::bad_input("--init-pose", format!("`{spec}`: {e}")))?;
        initial_poses.insert(robot.to_string(), at);
    }
    run(NodeOptions {
        robots,
        merging_rate: rate,
        estimation_rate,
        discovery_rate,
        resolution,
        rule: rule.into(),
        domain,
        initial_poses,
        max_cells,
        duration,
        align: mrmap::merge::command::align_options(ambiguity_ratio, false)?,
        temporal: Default::default(),
        out,
    })?;
    Ok(ExitCode::SUCCESS)
}

#[cfg(feature = "ros2")]
fn robot_command(args: cli::RobotArgs) -> anyhow::Result<ExitCode> {
    use mrmap::ros2::robot_node::{RobotOptions, run};
    let cli::RobotArgs {
        name,
        scenario,
        domain,
        map_rate,
        idle,
        duration,
        resolution,
        no_loop_closure,
        out,
    } = args;
    let (mut slam, mount) = match &scenario {
        Some(path) => {
            let scenario = resolve_telling(path, None)?;
            let Some(spec) = scenario.robots.iter().find(|r| r.name == name) else {
                let names: Vec<&str> = scenario.robots.iter().map(|r| r.name.as_str()).collect();
                return Err(mrmap::Error::bad_input(
                    path,
                    format!("no robot `{name}` (it has {})", names.join(", ")),
                )
                .into());
            };
            (
                SlamOptions::from_spec(&spec.slam),
                Some(spec.lidar.mount_pose()),
            )
        }
        None => (SlamOptions::for_logs(), None),
    };
    if let Some(r) = resolution {
        slam.resolution = check_cell_size(r)?;
    }
    if no_loop_closure {
        slam.loop_closure = None;
    }
    run(RobotOptions {
        name,
        domain: ros_domain(domain)?,
        slam,
        mount,
        map_period: 1.0 / map_rate,
        idle,
        duration,
        out,
    })?;
    Ok(ExitCode::SUCCESS)
}

#[cfg(not(feature = "ros2"))]
fn robot_command(_: cli::RobotArgs) -> anyhow::Result<ExitCode> {
    Err(mrmap::ros2::without_ros2("robot").into())
}

#[cfg(not(feature = "ros2"))]
fn merge_node_command(_: cli::MergeNodeArgs) -> anyhow::Result<ExitCode> {
    Err(mrmap::ros2::without_ros2("merge-node").into())
}

/// `--resolution` as a cell size: a finite number of at least a millimetre.
fn check_cell_size(resolution: f64) -> mrmap::Result<f64> {
    if resolution.is_finite() && resolution >= 0.001 {
        Ok(resolution)
    } else {
        Err(mrmap::Error::bad_input(
            "--resolution",
            format!("must be at least 0.001 m, found {resolution}"),
        ))
    }
}

/// The scenario named on the command line, its warnings told on stderr.
fn resolve_telling(
    arg: &std::path::Path,
    sidecar: Option<&std::path::Path>,
) -> mrmap::Result<mrmap::scenario::Scenario> {
    let (scenario, lines) = builtin::resolve_with(arg, sidecar)?;
    for line in &lines {
        eprintln!("{line}");
    }
    Ok(scenario)
}

fn print_score(r: &mrmap::score::command::ScoreReport) {
    let s = &r.score;
    let [x, y, t] = r.map_in_truth;
    println!(
        "{} against {} (placed by {}: x {x:.3} m, y {y:.3} m, theta {t:.4} rad; compared on {} m cells)",
        r.map, r.truth, r.placement, s.evaluated_resolution_m
    );
    let row = |name: &str, v: f64| println!("  {name:<34} {v:>8.3}");
    row("occupied precision", s.occupied.precision);
    row("occupied recall", s.occupied.recall);
    row("occupied F1", s.occupied.f1);
    row("occupied F1 (1 cell tolerance)", s.occupied_tol1.f1);
    row("occupied F1 (2 cells tolerance)", s.occupied_tol2.f1);
    row("free F1", s.free.f1);
    row("Cohen's kappa", s.kappa);
    row("acceptance index", s.acceptance);
    row("coverage of the truth's free space", s.coverage);
    row("chamfer map -> truth (m)", s.chamfer_map_to_truth_m);
    row("chamfer truth -> map (m)", s.chamfer_truth_to_map_m);
    row(
        "Hausdorff-95 map -> truth (m)",
        s.hausdorff95_map_to_truth_m,
    );
    row(
        "Hausdorff-95 truth -> map (m)",
        s.hausdorff95_truth_to_map_m,
    );
    row("false-free rate", s.false_free_rate);
}

fn print_merge(r: &mrmap::merge::command::MergeReport) {
    println!(
        "{:<5} {:<40} {:>6} {:>9} {:>9} {:>8} {:>10} {:>8}",
        "index", "file", "merged", "x", "y", "theta", "acceptance", "overlap"
    );
    let num = |v: Option<f64>, d: usize| v.map_or("-".into(), |v| format!("{v:.d$}"));
    for t in &r.transforms {
        println!(
            "{:<5} {:<40} {:>6} {:>9} {:>9} {:>8} {:>10} {:>8}",
            t.index,
            t.file,
            if t.merged { "yes" } else { "no" },
            num(t.x, 3),
            num(t.y, 3),
            num(t.theta, 4),
            num(t.acceptance, 3),
            t.overlap_cells.map_or("-".into(), |c| c.to_string())
        );
        if let Some(reason) = &t.reason {
            println!("      {reason}");
        }
    }
    for l in r.loops.iter().filter(|l| !l.consistent) {
        println!(
            "loop {}-{} inconsistent: {:.3} m, {:.2}°",
            l.a, l.b, l.translation_error_m, l.rotation_error_deg
        );
    }
    println!(
        "merged {} of {} maps into {} ({}×{} at {} m, rule {})",
        r.merged,
        r.transforms.len(),
        r.output,
        r.width,
        r.height,
        r.resolution,
        r.rule
    );
}

#[cfg(feature = "viewer")]
fn view(
    mut scenario: mrmap::scenario::Scenario,
    out: PathBuf,
    seed: Option<u64>,
    speed: f64,
    play: bool,
    screenshot: Option<(PathBuf, f64)>,
    global: Option<(PathBuf, usize)>,
) -> anyhow::Result<()> {
    use mrmap::view::{AutoScreenshot, ViewerOptions};
    let bad = |m: String| mrmap::Error::bad_input("mrmap view", m);
    if !(speed.is_finite() && speed > 0.0) {
        return Err(bad(format!("--speed must be a positive number, not {speed}")).into());
    }
    if let Some((_, at)) = &screenshot
        && !(at.is_finite() && *at >= 0.0)
    {
        return Err(bad(format!("--at must be a time in seconds, not {at}")).into());
    }
    if let Some(seed) = seed {
        scenario.seed = seed;
    }
    let options = ViewerOptions {
        out,
        play: play || screenshot.is_some(),
        speed,
        auto_screenshot: screenshot.map(|(path, at)| AutoScreenshot { at, path }),
    };
    let global = match global {
        Some((path, max_cells)) => {
            Some(mrmap::grid::MapServerMap::load_within(&path, max_cells)?.to_occupancy())
        }
        None => None,
    };
    mrmap::view::run(scenario, options, global)?;
    Ok(())
}

#[cfg(not(feature = "viewer"))]
fn view(
    _: mrmap::scenario::Scenario,
    _: PathBuf,
    _: Option<u64>,
    _: f64,
    _: bool,
    _: Option<(PathBuf, f64)>,
    _: Option<(PathBuf, usize)>,
) -> anyhow::Result<()> {
    Err(mrmap::Error::bad_input(
        "mrmap view",
        "this mrmap was built without the viewer: build it with `cargo build --release --features viewer`",
    )
    .into())
}

fn evaluate_merge(
    per_band: usize,
    different: usize,
    seed: u64,
    data: Option<PathBuf>,
    json: Option<PathBuf>,
    picture: Option<&Path>,
    options: &mrmap::merge::AlignOptions,
) -> anyhow::Result<()> {
    use mrmap::merge::evaluation::{
        self, Outcome, cases, run_case, standard_sources, summarise, summarise_sources,
    };
    if per_band == 0 && different == 0 {
        return Err(mrmap::Error::bad_input(
            "--per-band, --different",
            "both 0: no case to measure",
        )
        .into());
    }
    let data = data.or_else(|| {
        let d = PathBuf::from("../shared/data/maps");
        d.is_dir().then_some(d)
    });
    if let Some(d) = &data
        && !d.is_dir()
    {
        return Err(mrmap::Error::bad_input(d, "not a folder").into());
    }
    let sources = standard_sources(data.as_deref());
    let names: Vec<&str> = sources.iter().map(|s| s.name.as_str()).collect();
    eprintln!("sources: {}", names.join(", "));
    let all = cases(&sources, per_band, different, seed);
    let results = with_progress(&all, |c| run_case(c, options));
    let summary = summarise(&results);
    let by_source = summarise_sources(&results);
    for (title, table) in [("band", &summary), ("source", &by_source)] {
        println!(
            "{:<28} {:>5} {:>7} {:>5} {:>7} {:>9} {:>7} {:>7} {:>7} {:>9}",
            title,
            "cases",
            "success",
            "wrong",
            "refused",
            "ambiguous",
            "rate",
            "indist.",
            "rate*",
            "median ms"
        );
        for s in table {
            println!(
                "{:<28} {:>5} {:>7} {:>5} {:>7} {:>9} {:>6.1}% {:>7} {:>6.1}% {:>9.1}",
                s.band,
                s.cases,
                s.success,
                s.wrong,
                s.refused,
                s.ambiguous,
                100.0 * s.rate,
                s.indistinguishable,
                100.0 * s.rate_distinguishable,
                s.median_ms
            );
        }
        println!();
    }
    let wrong = results
        .iter()
        .filter(|r| r.outcome == Outcome::WrongMerge)
        .count();
    let excusable = results
        .iter()
        .filter(|r| r.outcome == Outcome::WrongMerge && r.indistinguishable)
        .count();
    let near = results.iter().filter(|r| r.near_miss).count();
    println!(
        "{} cases, {wrong} wrong merges ({excusable} of them onto a transform that fits the maps at least as well as the answer; {near} in the right place but beyond {}° or {} cells, within {}° and {} cells)",
        results.len(),
        evaluation::SUCCESS_DEG,
        evaluation::SUCCESS_CELLS,
        evaluation::NEAR_MISS_DEG,
        evaluation::NEAR_MISS_CELLS
    );
    println!(
        "indist.: another transform fits the two maps at least as well as the answer; rate*: success share of the other cases"
    );
    if let Some(dir) = picture {
        mrmap::evaluate::pictures::of_views(dir, &all, &results, &summary)?;
    }
    if let Some(path) = json {
        mrmap::io::atomic::write_json(
            &path,
            &serde_json::json!({ "summary": summary, "by_source": by_source, "cases": results }),
        )?;
    }
    Ok(())
}

/// `f` of every item, one at a time, with a progress bar on stderr. Each case is timed, so each
/// has the machine to itself and its own searches on every core: two cases at once would each
/// take longer than alone.
fn with_progress<T, R>(items: &[T], f: impl Fn(&T) -> R) -> Vec<R> {
    let bar = indicatif::ProgressBar::new(items.len() as u64);
    let out = items
        .iter()
        .map(|item| {
            let r = f(item);
            bar.inc(1);
            r
        })
        .collect();
    bar.finish_and_clear();
    out
}

fn log_pieces_of(
    dir: &Path,
    options: &mrmap::evaluate::log_pieces::LogBenchmarkOptions,
) -> anyhow::Result<(Vec<PieceMap>, Vec<RealCase>)> {
    use mrmap::evaluate::log_pieces::{self, build, logs_in};
    if !dir.is_dir() {
        return Err(mrmap::Error::bad_input(dir, "not a folder").into());
    }
    let logs = logs_in(dir)?;
    eprintln!(
        "logs: {} (each cut into 3-4 pieces, each mapped by its own SLAM run)",
        logs.iter()
            .map(|l| log_pieces::building_of(l))
            .collect::<Vec<_>>()
            .join(", ")
    );
    Ok(build(&logs, options)?)
}

fn floorplan_maps_of(
    dir: &Path,
    options: &mrmap::evaluate::floorplan_tours::FloorplanBenchmarkOptions,
) -> anyhow::Result<(Vec<PieceMap>, Vec<RealCase>)> {
    use mrmap::evaluate::floorplan_tours::{build, floorplans_in};
    if !dir.is_dir() {
        return Err(mrmap::Error::bad_input(dir, "not a folder").into());
    }
    let plans = floorplans_in(dir)?;
    eprintln!(
        "floorplans: {} ({} robots each on its own tour, each mapping with its own SLAM)",
        plans
            .iter()
            .map(|p| p.name.as_str())
            .collect::<Vec<_>>()
            .join(", "),
        options.robots
    );
    Ok(build(&plans, options)?)
}

/// The report of a benchmark of partial maps made by SLAM runs (log pieces or simulated tours).
fn evaluate_pieces(
    pieces: &[PieceMap],
    cases: &[RealCase],
    align: &mrmap::merge::AlignOptions,
    json: Option<PathBuf>,
    save_cases: Option<PathBuf>,
    picture: Option<&Path>,
) -> anyhow::Result<()> {
    use mrmap::evaluate::log_pieces::{self, RealCaseResult, run_case, summarise_by};
    use mrmap::merge::evaluation::Outcome;
    let results: Vec<RealCaseResult> = with_progress(cases, |c| run_case(c, pieces, align));
    let by_band = summarise_by(&results, |r| r.band.clone());
    let by_building = summarise_by(&results, |r| {
        if r.band == log_pieces::DIFFERENT {
            log_pieces::DIFFERENT.to_string()
        } else {
            r.a.split('/').next().unwrap_or("").to_string()
        }
    });
    for (title, table) in [("band", &by_band), ("building", &by_building)] {
        println!(
            "{:<20} {:>5} {:>7} {:>5} {:>7} {:>9} {:>7} {:>6} {:>9}",
            title,
            "cases",
            "success",
            "wrong",
            "refused",
            "ambiguous",
            "rate",
            "broken",
            "median ms"
        );
        for s in table {
            println!(
                "{:<20} {:>5} {:>7} {:>5} {:>7} {:>9} {:>6.1}% {:>6} {:>9.1}",
                s.group,
                s.cases,
                s.success,
                s.wrong,
                s.refused,
                s.ambiguous,
                100.0 * s.rate,
                s.broken,
                s.median_ms
            );
        }
        println!();
    }
    let counted = |o: Outcome| {
        results
            .iter()
            .filter(|r| !r.broken && r.outcome == o)
            .count()
    };
    let broken = results.iter().filter(|r| r.broken).count();
    let near = results.iter().filter(|r| !r.broken && r.near_miss).count();
    println!(
        "{} pieces, {} cases: {} merged within {}° and {} cells, {} wrong merges ({near} of them in the right place, within {}° and {} cells), {} refused; {broken} cases apart (a SLAM map broken near the shared area)",
        pieces.len(),
        results.len(),
        counted(Outcome::Success),
        mrmap::merge::evaluation::SUCCESS_DEG,
        mrmap::merge::evaluation::SUCCESS_CELLS,
        counted(Outcome::WrongMerge),
        mrmap::merge::evaluation::NEAR_MISS_DEG,
        mrmap::merge::evaluation::NEAR_MISS_CELLS,
        counted(Outcome::Refused),
    );
    let mut moved: Vec<(f64, f64)> = results.iter().filter_map(|r| r.truth_refinement).collect();
    if !moved.is_empty() {
        let median = |k: fn(&(f64, f64)) -> f64, v: &mut Vec<(f64, f64)>| {
            v.sort_by(|x, y| k(x).total_cmp(&k(y)));
            k(&v[v.len() / 2])
        };
        let (deg, m) = (median(|x| x.0, &mut moved), median(|x| x.1, &mut moved));
        println!(
            "the truths, fitted to the corrected poses near the shared area, moved by a median {deg:.2}° and {m:.3} m when refined on the maps' walls ({} of {} refined; the rest kept the fit)",
            moved.len(),
            results.iter().filter(|r| r.truth.is_some()).count()
        );
    }
    for r in results
        .iter()
        .filter(|r| !r.broken && r.outcome == Outcome::WrongMerge)
    {
        if let Some(res) = r.reference_residual_m {
            println!(
                "wrong merge {} + {}: {:.2}° and {:.3} m off; B's scans near A lie {:.3} m RMS from their corrected poses when placed by the merge, {:.3} m by the truth",
                r.a,
                r.b,
                r.rotation_error_deg.unwrap_or(f64::NAN),
                r.translation_error_m.unwrap_or(f64::NAN),
                res.merge,
                res.truth
            );
        }
    }
    if let Some(dir) = save_cases {
        mrmap::evaluate::saved_cases::save_cases(&dir, pieces, cases, &results)?;
    }
    if let Some(dir) = picture {
        mrmap::evaluate::pictures::of_pieces(
            dir,
            "SLAM-made partial maps",
            pieces,
            cases,
            &results,
            &by_band,
        )?;
    }
    if let Some(path) = json {
        let fits: Vec<_> = pieces
            .iter()
            .map(|p| {
                serde_json::json!({
                    "piece": p.name(), "scans": [p.scans.0, p.scans.1],
                    "resolution": p.map.geometry().resolution(),
                    "fit_residual_m": p.fit_residual_m,
                })
            })
            .collect();
        mrmap::io::atomic::write_json(
            &path,
            &serde_json::json!({ "by_band": by_band, "by_building": by_building, "pieces": fits, "cases": results }),
        )?;
    }
    Ok(())
}

fn parse_noise(text: &str) -> Result<OdometryNoise, mrmap::Error> {
    let bad = |m: String| mrmap::Error::bad_input("--odom-noise", m);
    let v: Vec<f64> = text
        .split(',')
        .map(|f| f.trim().parse::<f64>())
        .collect::<Result<_, _>>()
        .map_err(|e| bad(format!("`{text}`: {e}")))?;
    match v[..] {
        [alpha1, alpha2, alpha3, alpha4] if v.iter().all(|a| a.is_finite() && *a >= 0.0) => {
            Ok(OdometryNoise {
                alpha1,
                alpha2,
                alpha3,
                alpha4,
            })
        }
        _ => Err(bad(format!(
            "`{text}`: expected four non-negative numbers a1,a2,a3,a4"
        ))),
    }
}

fn print_slam(r: &ReplayReport, out: &Path) {
    println!(
        "{} log {} ({}): {} scans, {:.2} ms per scan, map {}x{} at {} m",
        r.format, r.log, r.robot, r.scans, r.ms_per_scan, r.map_width, r.map_height, r.resolution
    );
    let line = |what: &str, ate: &Option<AbsoluteError>, rpe: &Option<RelativeError>| {
        println!(
            "{what:<10} ATE {:>8} m   RPE(1 m) {:>8} m {:>7} deg",
            ate.map_or("-".into(), |a| format!("{:.4}", a.rmse_m)),
            rpe.map_or("-".into(), |r| format!("{:.4}", r.mean_translation_m)),
            rpe.map_or("-".into(), |r| format!("{:.3}", r.mean_rotation_deg)),
        );
    };
    println!("against the log's own poses:");
    line("slam", &r.ate, &r.rpe_1m);
    if let Some(a) = &r.ate_aligned {
        println!(
            "aligned    ATE {:>8.4} m   (slam after the rigid fit to the reference)",
            a.rmse_m
        );
    }
    line("odometry", &r.odometry_ate, &r.odometry_rpe_1m);
    if let Some(c) = &r.consistency {
        let figure = |c: &Consistency| {
            format!(
                "{:.3} of returns within {} m of another pass's, {:.1} cm mean",
                c.revisited_share,
                ConsistencyOptions::default().radius_m,
                100.0 * c.mean_m
            )
        };
        println!("passes     slam {}", figure(&c.slam));
        if let Some(reference) = &c.reference {
            println!("           reference {}", figure(reference));
        }
    }
    if let Some(n) = &r.neighbours {
        let reference = n.reference.map_or(String::new(), |f| {
            format!(", reference {:.2} cm", 100.0 * f.median_m)
        });
        let closer = n.slam_closer_share.map_or(String::new(), |s| {
            format!("; the slam's pose closer in {:.0} % of scans", 100.0 * s)
        });
        println!(
            "neighbours slam {:.2} cm{reference} median from a scan's returns to its neighbours'{closer}",
            100.0 * n.slam.median_m
        );
    }
    if let Some(lc) = &r.loop_closure {
        println!(
            "loop closure: {} submaps, {} closures found, {} kept, {} rejected, {} held for agreement ({} confirmed); {} optimisations in {:.3} s, search {:.3} s",
            lc.submaps,
            lc.closures_found,
            lc.closures_accepted,
            lc.closures_rejected,
            lc.closures_held,
            lc.closures_confirmed,
            lc.optimizations,
            lc.optimizer_seconds,
            lc.search_seconds
        );
    }
    println!(
        "results in {}/ (map.yaml, map.pgm, trajectory.csv, odometry.csv, slam.json, slam.png)",
        out.display()
    );
}

fn print_run(report: &Report, out: &Path) {
    println!(
        "scenario {}: {:.1} s simulated in {:.2} s ({:.0}× real time: simulation, SLAM, exchange and merging), seed {}",
        report.scenario,
        report.sim_seconds,
        report.wall_seconds,
        report.realtime_factor,
        report.seed
    );
    println!(
        "{:<12} {:>10} {:>10} {:>10} {:>10} {:>12} {:>14}",
        "robot", "distance", "collisions", "SLAM ATE", "odom ATE", "map F1 (1c)", "merged F1 (1c)"
    );
    let metres = |v: Option<f64>| v.map_or("-".to_string(), |v| format!("{v:.3} m"));
    for r in &report.robots {
        println!(
            "{:<12} {:>8.2} m {:>10} {:>10} {:>10} {:>12.3} {:>14}",
            r.name,
            r.distance_m,
            r.collisions,
            metres(r.slam.ate.map(|a| a.rmse_m)),
            metres(r.slam.odometry_ate.map(|a| a.rmse_m)),
            r.map.occupied_tol1.f1,
            r.merged_map.as_ref().map_or("-".to_string(), |m| format!(
                "{:.3} ({})",
                m.score.occupied_tol1.f1,
                m.maps.len()
            ))
        );
    }
    let e = &report.exchange;
    if e.policy != "none" {
        println!(
            "exchange {}: {} maps sent ({:.0} kB), {} received, {} failed; {} alignments",
            e.policy,
            e.sends,
            e.bytes_sent as f64 / 1000.0,
            e.receives,
            e.failures,
            e.alignments
        );
        if let Some(first) = e
            .timeline
            .iter()
            .find(|t| t.maps.len() == report.robots.len())
        {
            println!(
                "first map holding every robot's: {} at {:.1} s",
                first.by, first.time
            );
        }
    }
    let by = &report.global.made_by;
    for m in &report.merges {
        let state = match m.state {
            Some(mrmap::merge::temporal::PairState::Pending) => " (pending: not confirmed)",
            _ => "",
        };
        match (m.rotation_error_deg, m.translation_error_m) {
            (Some(r), Some(t)) => println!(
                "merge {} + {} at {by}: used, off the truth by {r:.2}° and {t:.3} m",
                m.a, m.b
            ),
            _ => println!(
                "merge {} + {} at {by}: not merged{state} (latest: {:?}, {})",
                m.a, m.b, m.status, m.reason
            ),
        }
    }
    println!(
        "global map by {by} ({} m, frame of {}) holds {} robot(s): occupied F1 (1 cell) {:.3}, coverage {:.3}",
        report.global.resolution,
        report.global.frame,
        report.global.merged.len(),
        report.global.map.occupied_tol1.f1,
        report.global.map.coverage
    );
    println!(
        "results in {}/ (report.json, events.jsonl, global.yaml, robots/<name>/, pictures/, truth.yaml, trajectories.csv, scans.log)",
        out.display()
    );
}
