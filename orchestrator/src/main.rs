//! `jellybatch`: parameter studies of swimming jellyfish.
//!
//! Study files go in with `submit`, run with `run` (resumable after any interruption), and
//! come out with `status`, `export` and `report`; `simulate`, `verify` and `example` run
//! the solver directly.
//!
//! This file only parses the command line (`commands::flags`) and calls the command's
//! function in the library's `commands`.

use clap::Parser;
use orchestrator::commands::flags::{Cli, Command};
use orchestrator::commands::{
    example, export, plan, queue, report, run, simulate, status, submit, verify,
};
use orchestrator::exec::runone;
use std::process::ExitCode;

fn main() -> ExitCode {
    let cli = Cli::parse();
    // A supervisor outlives a closed pipe or terminal (its writes go through
    // platform::console); everything else ends quietly when its reader goes away.
    if !matches!(cli.command, Command::Run(_) | Command::RunOne { .. }) {
        orchestrator::platform::console::quit_on_closed_pipe();
    }
    let db = cli.db;
    match cli.command {
        Command::Submit {
            files,
            profile,
            keep_removed,
            executor,
            partition,
        } => submit::submit(
            &db,
            &files,
            profile.as_deref(),
            keep_removed,
            &executor,
            partition.as_deref(),
        ),
        Command::Plan {
            files,
            calibrate,
            profile,
            jobs,
            json,
        } => plan::plan(&db, &files, calibrate, profile.as_deref(), jobs, json),
        Command::Run(args) => run::run(&db, args),
        Command::RunOne { dir, threads } => runone::run_one(&dir, threads),
        Command::Status {
            study,
            filter,
            json,
        } => status::status(&db, study.as_deref(), filter.as_deref(), json),
        Command::Log { job, lines } => status::log(&db, &job, lines),
        Command::Export {
            csv: _,
            studies,
            output,
            filter,
        } => export::export(&db, &studies, output.as_deref(), filter.as_deref()),
        Command::Report { study, out, html } => report::report(&db, study.as_deref(), out, html),
        Command::Recommend { study } => report::recommend(&db, &study),
        Command::PlotField { job, times, out } => report::plot_field(&db, &job, &times, out),
        Command::Cancel { study, keys } => queue::cancel(&db, study.as_deref(), &keys),
        Command::Retry { study, keys } => queue::retry(&db, study.as_deref(), &keys),
        Command::Verify { cases, json, list } => verify::verify(cases, json, list),
        Command::Example { n, t_end, json } => example::run(n, t_end, json),
        Command::Simulate(args) => simulate::run(args),
    }
}
