//! `jellybatch simulate SCENE`: one job of a scene, its report printed as JSON.

use super::exit::bad_input;
use super::flags::SimulateArgs;
use crate::scene::Scene;
use solver::scenes::driver::{drive, Cadence, Observer};
use solver::scenes::job::SceneJob;
use solver::scenes::overrides::{parse_assignment, parse_value};
use std::process::ExitCode;
use std::time::Instant;

/// Runs one job of the scene on its own pool of `args.threads` threads.
pub fn run(args: SimulateArgs) -> ExitCode {
    if args.threads == 0 {
        return bad_input("--threads must be at least 1");
    }
    match crate::exec::runone::job_pool(args.threads) {
        Ok(pool) => pool.install(|| simulate(args)),
        Err(e) => bad_input(&e),
    }
}

/// Runs one job of the scene and prints its report.
fn simulate(args: SimulateArgs) -> ExitCode {
    let scene = match Scene::by_name(&args.scene) {
        Ok(s) => s,
        Err(e) => return usage(&e.to_string()),
    };
    if args.list_params {
        list_params(scene);
        return ExitCode::SUCCESS;
    }
    let mut sets = Vec::new();
    for s in &args.sets {
        match parse_assignment(s) {
            Ok((k, v)) => sets.push((k, parse_value(&v))),
            Err(e) => return usage(&format!("--set: {e}")),
        }
    }
    let params = match scene.resolve(&sets) {
        Ok(p) => p,
        Err(e) => return usage(&format!("--set: {e}")),
    };
    let mode = args.mode.as_deref().unwrap_or(scene.modes()[0]);
    if let Err(e) = scene.check_mode(mode) {
        return usage(&format!("--mode: {e}"));
    }
    let cycles = args.cycles.unwrap_or(match (scene, mode) {
        (Scene::Ch3, "free-vibration") => 3.0,
        (Scene::Ch3, _) => 5.0,
        _ => 2.0,
    });
    let mut run = match scene.start(&params, mode, cycles) {
        Ok(r) => r,
        Err(e) => return usage(&e.to_string()),
    };
    eprintln!("{} {mode}: {}", args.scene, run.job().describe());
    let mut printer = CyclePrinter {
        started: Instant::now(),
        cycles_done: 0,
    };
    let Ok(_) = drive(run.job_mut(), Cadence::default(), &mut printer);
    if let Some(path) = &args.series {
        let text = run.series_csv();
        if let Err(e) = solver::checkpoint::write_atomically(path, text.as_bytes()) {
            eprintln!("jellybatch simulate: --series: {e}");
            return ExitCode::FAILURE;
        }
    }
    let report = run.job().job_report();
    println!(
        "{}",
        serde_json::to_string_pretty(&report.report).expect("report serialises")
    );
    match report.diverged {
        None => ExitCode::SUCCESS,
        Some(d) => {
            eprintln!("jellybatch simulate: {d}");
            ExitCode::FAILURE
        }
    }
}

/// Prints a line at the end of every cycle.
struct CyclePrinter {
    started: Instant,
    cycles_done: u64,
}

impl Observer for CyclePrinter {
    type Error = std::convert::Infallible;

    fn progressed(&mut self, job: &dyn SceneJob, finished: bool) -> Result<(), Self::Error> {
        let (done, total) = job.steps();
        let cycles = done / job.steps_per_cycle().max(1);
        if cycles > self.cycles_done && !finished {
            self.cycles_done = cycles;
            eprintln!(
                "  t = {:.3} ({done} / {total} steps, {:.1} s)",
                job.time(),
                self.started.elapsed().as_secs_f64()
            );
        }
        Ok(())
    }
}

/// Prints the scene's parameters and their defaults as JSON (stdout) and the keys left
/// out of it at their defaults, which can still be set (stderr, so stdout stays JSON).
fn list_params(scene: Scene) {
    let value = scene.resolve(&[]).expect("the defaults are valid");
    println!(
        "{}",
        serde_json::to_string_pretty(&value).expect("JSON prints")
    );
    let omitted: Vec<String> = scene
        .keys()
        .into_iter()
        .filter(|k| value.get(k).is_none())
        .collect();
    if !omitted.is_empty() {
        eprintln!(
            "also settable, left out above at their defaults: {}",
            omitted.join(", ")
        );
    }
}

fn usage(msg: &str) -> ExitCode {
    eprintln!("jellybatch simulate: {msg}");
    ExitCode::from(2)
}
