//! `jellybatch simulate SCENE`: one job of a scene, its report printed as JSON.

use orchestrator::scene::series_text;
use solver::scenes::oblate_bell::{OblateBell, OblateBellRun, SAMPLE_COLUMNS};
use solver::scenes::overrides::{parse_assignment, OverrideError};
use solver::scenes::prolate_bell::{BellRun, Mode, ProlateBell, RunOutcome, SERIES_COLUMNS};
use std::path::PathBuf;
use std::process::ExitCode;

/// What `simulate` was asked to do.
pub struct SimulateArgs {
    pub scene: String,
    pub mode: String,
    pub sets: Vec<String>,
    pub cycles: Option<f64>,
    pub series: Option<PathBuf>,
    pub list: bool,
}

/// The scenes `simulate` knows.
pub const SCENES: &[(&str, &str)] = &[
    (
        "ch3",
        "2D prolate bell of springs and beams (seed ch. 3); modes free-vibration, driven",
    ),
    (
        "ch4",
        "3D oblate IBFE bell, uniform active tension (seed ch. 4, Table 4.1)",
    ),
    (
        "ch5",
        "the ch. 4 bell with Re set by the viscosity (seed ch. 5; --set re=...)",
    ),
    (
        "ch6",
        "3D oblate IBFE bell turning: a travelling tension wave (seed ch. 6, Table 6.1)",
    ),
];

pub fn run(args: SimulateArgs) -> ExitCode {
    match args.scene.as_str() {
        "ch3" => ch3(args),
        "ch4" | "ch5" => oblate(args, OblateBell::default()),
        "ch6" => oblate(args, OblateBell::turning()),
        other => {
            eprintln!(
                "jellybatch simulate: unknown scene `{other}`; the scenes are: {}",
                SCENES.iter().map(|s| s.0).collect::<Vec<_>>().join(", ")
            );
            ExitCode::from(2)
        }
    }
}

fn ch3(args: SimulateArgs) -> ExitCode {
    let params = match parameters(&args, &ProlateBell::default(), ProlateBell::with_overrides) {
        Ok(p) => p,
        Err(code) => return code,
    };
    let mode: Mode = match args.mode.parse() {
        Ok(m) => m,
        Err(e) => return usage(&format!("--mode: {e}")),
    };
    let cycles = args.cycles.unwrap_or(match mode {
        Mode::FreeVibration => 3.0,
        Mode::Driven => 5.0,
    });
    let mut job = match BellRun::new(&params, mode, cycles) {
        Ok(j) => j,
        Err(e) => return usage(&e),
    };
    let d = job.derived().clone();
    eprintln!(
        "ch3 {}: grid {}x{}, {} markers, dt {:.3e} (estimate {:.3e}), {} steps",
        args.mode, d.grid[0], d.grid[1], d.markers, d.dt, d.dt_estimate.structural, d.steps
    );
    let chunk = d.steps_per_cycle.max(1);
    while !job.advance(chunk) {
        eprintln!(
            "  t = {:.3} ({} / {} steps, {:.1} s)",
            job.sim.time(),
            job.sim.steps(),
            d.steps,
            job.report().wall_seconds
        );
    }
    let report = job.report();
    if let Some(path) = &args.series {
        if let Err(e) = write_series(path, &job.probe.series) {
            eprintln!("jellybatch simulate: --series {}: {e}", path.display());
            return ExitCode::FAILURE;
        }
    }
    println!(
        "{}",
        serde_json::to_string_pretty(&report).expect("report serialises")
    );
    match report.outcome {
        RunOutcome::Completed => ExitCode::SUCCESS,
        RunOutcome::Diverged(d) => {
            eprintln!(
                "jellybatch simulate: diverged at t = {:.4}: {}",
                d.time, d.reason
            );
            ExitCode::FAILURE
        }
    }
}

fn write_series(path: &std::path::Path, rows: &[[f64; 9]]) -> std::io::Result<()> {
    solver::checkpoint::write_atomically(path, series_text(&SERIES_COLUMNS, rows).as_bytes())
}

/// The scene's parameters with `--set` applied; `--list-params` (printing the defaults)
/// and bad input end the command with the returned code.
fn parameters<T: serde::Serialize + serde::de::DeserializeOwned>(
    args: &SimulateArgs,
    base: &T,
    apply: impl Fn(&T, &[(String, String)]) -> Result<T, OverrideError>,
) -> Result<T, ExitCode> {
    if args.list {
        let value = serde_json::to_value(base).expect("parameters serialise");
        println!(
            "{}",
            serde_json::to_string_pretty(&value).expect("JSON prints")
        );
        // Keys left out of the JSON at their defaults (so that old job keys stay
        // unchanged) can still be set; stderr keeps stdout valid JSON.
        let omitted: Vec<String> = solver::scenes::overrides::keys(base)
            .into_iter()
            .filter(|k| value.get(k).is_none())
            .collect();
        if !omitted.is_empty() {
            eprintln!(
                "also settable, left out above at their defaults: {}",
                omitted.join(", ")
            );
        }
        return Err(ExitCode::SUCCESS);
    }
    let mut sets = Vec::new();
    for s in &args.sets {
        match parse_assignment(s) {
            Ok(kv) => sets.push(kv),
            Err(e) => return Err(usage(&format!("--set: {e}"))),
        }
    }
    apply(base, &sets).map_err(|e| usage(&format!("--set: {e}")))
}

fn usage(msg: &str) -> ExitCode {
    eprintln!("jellybatch simulate: {msg}");
    ExitCode::from(2)
}

fn oblate(args: SimulateArgs, base: OblateBell) -> ExitCode {
    let params = match parameters(&args, &base, OblateBell::with_overrides) {
        Ok(p) => p,
        Err(code) => return code,
    };
    let cycles = args.cycles.unwrap_or(2.0);
    if !(cycles >= 1.0 && cycles.fract() == 0.0) {
        return usage("--cycles: a whole number of cycles, at least 1");
    }
    let run = match OblateBellRun::new(&params) {
        Ok(r) => r,
        Err(e) => return usage(&e),
    };
    eprintln!(
        "{} bell: grid {:?}, {} cells, dt {:.3e} (estimate {:.3e}), {} steps per cycle{}",
        args.scene,
        run.sim.grid().n(),
        run.sim.structure().mesh.cell_count(),
        run.sim.params().dt,
        run.estimate.limit(),
        run.steps_per_cycle(),
        if params.adaptive_dt {
            " at the start; re-estimated every 1/20 cycle"
        } else {
            ""
        }
    );
    let mut report = run.run_cycles(cycles as u64);
    if let Some(path) = &args.series {
        let rows: Vec<[f64; 7]> = report.series.iter().map(|s| s.row()).collect();
        let text = series_text(&SAMPLE_COLUMNS, &rows);
        if let Err(e) = solver::checkpoint::write_atomically(path, text.as_bytes()) {
            eprintln!("jellybatch simulate: --series {}: {e}", path.display());
            return ExitCode::FAILURE;
        }
    }
    report.series.clear();
    println!(
        "{}",
        serde_json::to_string_pretty(&report).expect("report serialises")
    );
    match report.diverged {
        None => ExitCode::SUCCESS,
        Some(d) => {
            eprintln!("jellybatch simulate: {d}");
            ExitCode::FAILURE
        }
    }
}
