//! `jellybatch`: parameter studies of swimming jellyfish.
//!
//! For now the binary is a thin layer over the solver: `verify` runs the verification
//! cases and `example` runs the small built-in demonstration.

use clap::{Parser, Subcommand};
use std::process::ExitCode;

mod example;
mod simulate;

#[derive(Parser)]
#[command(
    name = "jellybatch",
    version,
    about = "Parameter studies of swimming jellyfish"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Run verification cases with known answers (all of them if none are named).
    Verify {
        /// Case names (see --list).
        cases: Vec<String>,
        /// Print the results as JSON.
        #[arg(long)]
        json: bool,
        /// List the cases and exit.
        #[arg(long)]
        list: bool,
    },
    /// Run the small built-in example: an elastic ellipse relaxing in fluid.
    Example {
        /// Grid cells per side.
        #[arg(long, default_value_t = 64)]
        n: usize,
        /// End time.
        #[arg(long, default_value_t = 1.0)]
        t_end: f64,
        /// Print the result as JSON.
        #[arg(long)]
        json: bool,
    },
    /// Run one job of a scene and print its report as JSON (e.g. `simulate ch3 --mode driven
    /// --set f=0.86 --cycles 5`).
    Simulate {
        /// The scene: ch3.
        scene: String,
        /// The experiment: free-vibration or driven (ch3).
        #[arg(long, default_value = "free-vibration")]
        mode: String,
        /// Override a scene parameter, `key=value` (repeatable; see --list-params).
        #[arg(long = "set", value_name = "KEY=VALUE")]
        sets: Vec<String>,
        /// Duration in cycles (driven: of 1/f; free vibration: of 1/f_ref).
        #[arg(long)]
        cycles: Option<f64>,
        /// Write the time series to this CSV file.
        #[arg(long)]
        series: Option<std::path::PathBuf>,
        /// Print the scene's parameters and their defaults as JSON and exit.
        #[arg(long)]
        list_params: bool,
    },
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    match cli.command {
        Command::Verify { cases, json, list } => verify(cases, json, list),
        Command::Example { n, t_end, json } => example::run(n, t_end, json),
        Command::Simulate {
            scene,
            mode,
            sets,
            cycles,
            series,
            list_params,
        } => simulate::run(simulate::SimulateArgs {
            scene,
            mode,
            sets,
            cycles,
            series,
            list: list_params,
        }),
    }
}

fn verify(cases: Vec<String>, json: bool, list: bool) -> ExitCode {
    use solver::verify::{run, CASES};
    if list {
        for (name, what) in CASES {
            println!("{name:22} {what}");
        }
        return ExitCode::SUCCESS;
    }
    let names: Vec<String> = if cases.is_empty() {
        CASES.iter().map(|c| c.0.to_string()).collect()
    } else {
        cases
    };
    let mut reports = Vec::new();
    for name in &names {
        match run(name) {
            Ok(r) => {
                if !json {
                    print_report(&r);
                }
                reports.push(r);
            }
            Err(e) => {
                eprintln!("jellybatch verify: {e}");
                return ExitCode::from(2);
            }
        }
    }
    let all_pass = reports.iter().all(|r| r.pass);
    if json {
        println!(
            "{}",
            serde_json::to_string_pretty(&serde_json::json!({
                "pass": all_pass,
                "cases": reports,
            }))
            .expect("reports serialise")
        );
    } else {
        let failed = reports.iter().filter(|r| !r.pass).count();
        println!("{} passed, {} failed", reports.len() - failed, failed);
    }
    if all_pass {
        ExitCode::SUCCESS
    } else {
        ExitCode::FAILURE
    }
}

fn print_report(r: &solver::verify::CaseReport) {
    println!(
        "== {} ({:.1} s) {}\n   {}",
        r.case,
        r.seconds,
        if r.pass { "PASS" } else { "FAIL" },
        r.description
    );
    for c in &r.checks {
        let reference = c
            .reference
            .map(|v| format!("  (reference {v:.6})"))
            .unwrap_or_default();
        println!(
            "   {:4} {:<58} measured {:<12.6e} expected {}{}",
            if c.pass { "PASS" } else { "FAIL" },
            c.name,
            c.measured,
            c.band(),
            reference
        );
    }
}
