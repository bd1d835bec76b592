//! The `mrmap` binary: parses the command line, calls the library, maps errors to exit codes
//! (2 for bad input, 1 for anything else).

mod cli;

use clap::Parser;
use cli::{Cli, Command};
use mrmap::run::{Report, RunOptions, run};
use mrmap::scenario::builtin;
use std::path::{Path, PathBuf};
use std::process::ExitCode;

fn main() -> ExitCode {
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
            };
            print_run(&run(scenario, &opts)?, &opts.out);
            Ok(ExitCode::SUCCESS)
        }
        Some(Command::Run {
            scenario,
            out,
            seed,
            duration,
            quiet,
        }) => {
            let scenario = builtin::resolve(&scenario)?;
            let opts = RunOptions {
                out,
                seed,
                duration,
                progress: !quiet,
            };
            print_run(&run(scenario, &opts)?, &opts.out);
            Ok(ExitCode::SUCCESS)
        }
    }
}

fn print_run(report: &Report, out: &Path) {
    println!(
        "scenario {}: {:.1} s simulated in {:.2} s ({:.0}× real time), seed {}",
        report.scenario,
        report.sim_seconds,
        report.wall_seconds,
        report.realtime_factor,
        report.seed
    );
    println!("{:<12} {:>10} {:>10}", "robot", "distance", "collisions");
    for r in &report.robots {
        println!(
            "{:<12} {:>8.2} m {:>10}",
            r.name, r.distance_m, r.collisions
        );
    }
    println!(
        "results in {}/ (report.json, truth.yaml, trajectories.csv, scans.log)",
        out.display()
    );
}
