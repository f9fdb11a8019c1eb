//! `jellybatch`: parameter studies of swimming jellyfish.
//!
//! Study files go in with `submit`, run with `run` (resumable after any interruption), and
//! come out with `status`, `export` and `report`; `simulate`, `verify` and `example` run
//! the solver directly.

use clap::{Parser, Subcommand};
use std::process::ExitCode;

use orchestrator::commands::{example, simulate};
use orchestrator::db;
use orchestrator::exec::{fields, rundir, runone, supervisor};
use orchestrator::model::filter::Filter;
use orchestrator::output::{export, log, plan, report, status};
use orchestrator::study;
use std::path::{Path, PathBuf};

const EXAMPLES: &str = "Examples:
  jellybatch plan studies/ch4.toml                # the jobs a file would create, and their cost
  jellybatch submit --profile quick studies/ch4.toml  # the same sweeps, coarse (study ch4-quick)
  jellybatch run --jobs 2                         # run everything queued; Ctrl-C checkpoints
  jellybatch status                               # jobs by state, what runs, what failed
  jellybatch export --csv -o results/ch4.csv      # one row per job
  jellybatch report ch4-quick                     # table and charts in results/reports/
  jellybatch recommend ch3-ladder                 # the cheapest rung within the tolerance
  jellybatch plot-field 107c02bbb8 --time 1.5     # a job's vorticity snapshot";

#[derive(Parser)]
#[command(
    name = "jellybatch",
    version,
    about = "Parameter studies of swimming jellyfish",
    after_help = EXAMPLES
)]
struct Cli {
    /// The job database (also JELLYBATCH_DB).
    #[arg(
        long,
        global = true,
        env = "JELLYBATCH_DB",
        default_value = "results/jellybatch.db"
    )]
    db: PathBuf,
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Check study files and add their jobs to the database (nothing is written if any
    /// file is bad).
    Submit {
        /// Study files (TOML).
        #[arg(required = true)]
        files: Vec<PathBuf>,
        /// Submit each file under this profile (`[profile.NAME]`, e.g. `quick`): the same
        /// sweeps on its coarser numerics, as study `<name>-<profile>`.
        #[arg(long)]
        profile: Option<String>,
        /// Keep the queued jobs that an edit of a submitted study dropped (they are not run
        /// while no study holds them); without it they are cancelled.
        #[arg(long)]
        keep_removed: bool,
        /// Where the jobs will run: local, or slurm (a job's memory is then checked against
        /// the largest node of the cluster, or of --partition, not this machine).
        #[arg(long, default_value = "local")]
        executor: String,
        /// With --executor slurm: the partition whose nodes the memory check uses.
        #[arg(long)]
        partition: Option<String>,
    },
    /// Print the jobs study files would create and their estimated cost, against the
    /// database if it exists (finished jobs cost nothing); writes nothing.
    Plan {
        /// Study files.
        #[arg(required_unless_present = "calibrate")]
        files: Vec<PathBuf>,
        /// Instead: compare the estimates of every study's succeeded jobs in the database
        /// with the CPU they took.
        #[arg(long, conflicts_with = "files")]
        calibrate: bool,
        /// Plan this profile of the file (`[profile.NAME]`).
        #[arg(long)]
        profile: Option<String>,
        /// Jobs at once for the wall-time projection.
        #[arg(long, default_value_t = default_jobs())]
        jobs: usize,
        /// Print as JSON.
        #[arg(long)]
        json: bool,
    },
    /// Run queued jobs, at most N at once, until none are left (Ctrl-C: checkpoint and stop).
    Run {
        /// Jobs at once (default: the machine's cores).
        #[arg(long, default_value_t = default_jobs())]
        jobs: usize,
        /// Heartbeat and progress interval, seconds.
        #[arg(long, default_value_t = 5.0)]
        heartbeat: f64,
        /// Seconds children get to checkpoint after an interrupt before they are killed.
        #[arg(long, default_value_t = 60.0)]
        grace: f64,
        /// Start at most this many attempts, then stop.
        #[arg(long)]
        max_attempts: Option<usize>,
        /// Cores the jobs may use in all (default: the machine's). A job that starts with
        /// nothing left queued behind it gets every core the running jobs leave idle, as
        /// threads; the others get one each.
        #[arg(long, default_value_t = default_jobs())]
        cores: usize,
        /// Where attempts run: local (child processes) or slurm (job arrays; the run
        /// directories must be on a filesystem the nodes share).
        #[arg(long, default_value = "local")]
        executor: String,
        #[command(flatten)]
        slurm: SlurmFlags,
    },
    /// Run one attempt of one job in its run directory (what `run` spawns; also the task of
    /// a cluster job array).
    RunOne {
        /// The run directory (holds spec.json).
        dir: PathBuf,
        /// Threads for the job (the results do not depend on the number).
        #[arg(long, default_value_t = 1)]
        threads: usize,
    },
    /// Jobs by state, running attempts, failures and the time left.
    Status {
        /// Only this study.
        study: Option<String>,
        /// Only the jobs matching this expression, listed one by one, e.g.
        /// `--where 'f>1 and force_scale=1'` (parameters as run, metrics, state, sub).
        #[arg(long = "where", value_name = "EXPR")]
        filter: Option<String>,
        /// Print as JSON.
        #[arg(long)]
        json: bool,
    },
    /// One job's history: its studies, attempts (UTC times, outcome, resources, code
    /// version), events and the end of its run log.
    Log {
        /// The job's key or a unique prefix of it.
        job: String,
        /// Lines of the run log to show.
        #[arg(long, default_value_t = 20)]
        lines: usize,
    },
    /// Write finished jobs as CSV: one row per job, parameter columns then metric columns.
    Export {
        /// CSV (the only format so far).
        #[arg(long, required = true)]
        csv: bool,
        /// Only these studies.
        studies: Vec<String>,
        /// Output file (default: standard output); `NAME.columns.json` (unit and meaning
        /// of each column, the cell markers) is written beside it.
        #[arg(short, long)]
        output: Option<PathBuf>,
        /// Only the jobs matching this expression (as `status --where`).
        #[arg(long = "where", value_name = "EXPR")]
        filter: Option<String>,
    },
    /// Tables in the terminal and charts (PNG and SVG) in reports/ beside the database.
    Report {
        /// Only this study.
        study: Option<String>,
        /// Directory for the charts (default: `reports/` beside the database).
        #[arg(long)]
        out: Option<PathBuf>,
        /// Also write one self-contained HTML page (figures inline) of the study, or of
        /// all studies (`report.html`), into the same directory.
        #[arg(long)]
        html: bool,
    },
    /// Print, for each resolution ladder of a study, the cheapest rung whose metrics are all
    /// within the ladder's tolerance of the finest rung, as the numerics to adopt.
    Recommend {
        /// The study.
        study: String,
    },
    /// Draw a job's saved vorticity snapshot nearest to each given time (PNG and SVG), with
    /// the structure on top: the full field in 2D, the xz-plane through the bell in 3D.
    PlotField {
        /// The job's key or a unique prefix of it.
        job: String,
        /// Simulation times (repeatable; the nearest saved snapshot is drawn).
        #[arg(long = "time", required = true)]
        times: Vec<f64>,
        /// Directory for the charts (default: `reports/` beside the database).
        #[arg(long)]
        out: Option<PathBuf>,
    },
    /// Cancel queued and blocked jobs of a study, or the jobs with the given key prefixes;
    /// a job whose attempt runs in Slurm is cancelled there too (`scancel`).
    Cancel {
        /// The study.
        study: Option<String>,
        /// Job key prefixes.
        #[arg(long = "key")]
        keys: Vec<String>,
    },
    /// Re-queue failed, diverged, cancelled and dep_failed jobs of a study, or given keys.
    Retry {
        /// The study.
        study: Option<String>,
        /// Job key prefixes.
        #[arg(long = "key")]
        keys: Vec<String>,
    },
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
        /// The scene: ch3, ch4, ch5, ch6.
        scene: String,
        /// The experiment: free-vibration or driven (ch3; the default is free-vibration),
        /// swim (ch4, ch5), turn (ch6).
        #[arg(long)]
        mode: Option<String>,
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
        /// Threads for the run (3D scenes use them; the results do not depend on the
        /// number).
        #[arg(long, default_value_t = 1)]
        threads: usize,
    },
}

/// `run`'s Slurm options (with `--executor slurm`; they override a study's `[slurm]`).
#[derive(clap::Args, Debug, Default)]
struct SlurmFlags {
    /// Slurm partition.
    #[arg(long)]
    partition: Option<String>,
    /// Slurm account.
    #[arg(long)]
    account: Option<String>,
    /// Slurm QoS.
    #[arg(long)]
    qos: Option<String>,
    /// Time limit per task (minutes, HH:MM:SS or D-HH:MM:SS; default: twice the job's
    /// estimate and 10 minutes).
    #[arg(long)]
    time: Option<String>,
    /// CPUs per task, the job's threads (default 1).
    #[arg(long)]
    cpus_per_task: Option<i64>,
    /// Memory per task (e.g. 4G; default: 1.5 times the peak of jobs of the same size, or
    /// the estimate).
    #[arg(long)]
    mem: Option<String>,
    /// Seconds before the time limit at which a task checkpoints and stops (default 120).
    #[arg(long)]
    signal_seconds: Option<i64>,
    /// Losses of a job's task in a row without a checkpoint after which the job ends
    /// failed (default 3).
    #[arg(long)]
    max_losses: Option<i64>,
    /// Further sbatch argument (repeatable), e.g. --sbatch-arg=--constraint=avx2.
    #[arg(long = "sbatch-arg", allow_hyphen_values = true)]
    sbatch_args: Vec<String>,
}

impl SlurmFlags {
    fn any(&self) -> bool {
        self.partition.is_some()
            || self.account.is_some()
            || self.qos.is_some()
            || self.time.is_some()
            || self.cpus_per_task.is_some()
            || self.mem.is_some()
            || self.signal_seconds.is_some()
            || self.max_losses.is_some()
            || !self.sbatch_args.is_empty()
    }

    fn options(&self) -> Result<orchestrator::model::slurm::SlurmOptions, String> {
        use orchestrator::model::slurm as s;
        /// A flag's value read by `parse`, its error naming the flag.
        fn read<V: Copy, T>(
            name: &str,
            value: Option<V>,
            parse: impl Fn(V) -> Result<T, String>,
        ) -> Result<Option<T>, String> {
            value
                .map(parse)
                .transpose()
                .map_err(|e| format!("--{name}: {e}"))
        }
        Ok(s::SlurmOptions {
            partition: read("partition", self.partition.as_deref(), s::parse_name)?,
            account: read("account", self.account.as_deref(), s::parse_name)?,
            qos: read("qos", self.qos.as_deref(), s::parse_name)?,
            time_minutes: read("time", self.time.as_deref(), s::parse_time)?,
            cpus_per_task: read("cpus-per-task", self.cpus_per_task, s::check_cpus)?,
            mem_mb: read("mem", self.mem.as_deref(), s::parse_mem)?,
            signal_seconds: read(
                "signal-seconds",
                self.signal_seconds,
                s::check_signal_seconds,
            )?,
            max_losses: read("max-losses", self.max_losses, s::check_max_losses)?,
            sbatch_args: self
                .sbatch_args
                .iter()
                .map(|a| s::check_sbatch_arg(a).map_err(|e| format!("--sbatch-arg: {e}")))
                .collect::<Result<_, _>>()?,
        })
    }
}

/// `run`'s arguments.
struct RunArgs {
    jobs: usize,
    heartbeat: f64,
    grace: f64,
    max_attempts: Option<usize>,
    cores: usize,
    executor: String,
    slurm: SlurmFlags,
}

/// `run`'s exit code when a job it ran ended failed or diverged (README, "Exit codes").
const EXIT_JOBS_FAILED: u8 = 3;
/// `run`'s exit code when a signal stopped it.
const EXIT_INTERRUPTED_RUN: u8 = 130;

/// A message on stderr that a closed pipe or a hung-up terminal cannot turn into a panic.
fn say(msg: &str) {
    orchestrator::platform::console::line(msg);
}

fn default_jobs() -> usize {
    std::thread::available_parallelism()
        .map(|n| n.get())
        .unwrap_or(1)
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    // A supervisor outlives a closed pipe or terminal (its writes go through
    // platform::console); everything else ends quietly when its reader goes away.
    if !matches!(cli.command, Command::Run { .. } | Command::RunOne { .. }) {
        orchestrator::platform::console::quit_on_closed_pipe();
    }
    let db = cli.db.clone();
    match cli.command {
        Command::Submit {
            files,
            profile,
            keep_removed,
            executor,
            partition,
        } => {
            let partition = match partition
                .as_deref()
                .map(orchestrator::model::slurm::parse_name)
                .transpose()
            {
                Ok(p) => p,
                Err(e) => return bad_input(&format!("--partition: {e}")),
            };
            match executor.as_str() {
                "local" if partition.is_some() => {
                    return bad_input("--partition needs --executor slurm")
                }
                "local" => {}
                "slurm" => {
                    if let Err(e) = bound_memory_by_slurm(partition.as_deref()) {
                        return e;
                    }
                }
                other => {
                    return bad_input(&format!(
                        "--executor: `{other}` is not an executor; use local or slurm"
                    ))
                }
            }
            submit(
                &db,
                &files,
                profile.as_deref(),
                db::SubmitOptions { keep_removed },
            )
        }
        Command::Plan {
            files,
            calibrate,
            profile,
            jobs,
            json,
        } => {
            if calibrate {
                return with_reader(&db, |d| {
                    plan::print_calibration(&plan::calibrate(d)?);
                    Ok(())
                });
            }
            let mut studies = Vec::new();
            for f in &files {
                match study::load_profile(f, profile.as_deref()) {
                    Ok(s) => studies.push(s),
                    Err(e) => return bad_input(&e.to_string()),
                }
            }
            // Against the database when there is one; plan never creates it.
            let known = if db.exists() {
                match db::Db::open_read_only(&db)
                    .map_err(|e| e.to_string())
                    .and_then(|d| plan::known(&d, &studies))
                {
                    Ok(k) => k,
                    Err(e) => return bad_input(&e),
                }
            } else {
                Default::default()
            };
            plan::print_all(&studies, &known, jobs, json);
            ExitCode::SUCCESS
        }
        Command::Run {
            jobs,
            heartbeat,
            grace,
            max_attempts,
            cores,
            executor,
            slurm,
        } => run(
            &db,
            RunArgs {
                jobs,
                heartbeat,
                grace,
                max_attempts,
                cores,
                executor,
                slurm,
            },
        ),
        Command::RunOne { dir, threads } => runone::run_one(&dir, threads),
        Command::Status {
            study,
            filter,
            json,
        } => match parse_filter(filter.as_deref()) {
            Ok(f) => with_selection(&db, |d| {
                status::print(d, study.as_deref(), f.as_ref(), json)
            }),
            Err(code) => code,
        },
        Command::Log { job, lines } => with_reader(&db, |d| log::print(d, &job, lines)),
        Command::Export {
            csv: _,
            studies,
            output,
            filter,
        } => match parse_filter(filter.as_deref()) {
            Ok(f) => with_selection(&db, |d| {
                export_csv(d, &studies, f.as_ref(), output.as_deref())
            }),
            Err(code) => code,
        },
        Command::Report { study, out, html } => with_reader(&db, |d| {
            let out = out.unwrap_or_else(|| reports_beside(&db));
            report::run(d, study.as_deref(), &out, html).map(|_| ())
        }),
        Command::Recommend { study } => with_reader(&db, |d| {
            let ladders = report::ladders(d, &study)?;
            if ladders.is_empty() {
                return Err(format!("study `{study}` declares no [[ladder]]"));
            }
            for e in &ladders {
                report::print_ladder(e);
                println!("{}", report::recommendation(e));
            }
            Ok(())
        }),
        Command::PlotField { job, times, out } => with_reader(&db, |d| {
            let out = out.unwrap_or_else(|| reports_beside(&db));
            let key = d.find_key(&job).map_err(|e| e.to_string())?;
            let (_, _, _, studies) = d.job_overview(&key).map_err(|e| e.to_string())?;
            let about = format!(
                "{} {}",
                &key[..10],
                studies.first().map(String::as_str).unwrap_or("")
            );
            for png in fields::plot(&d.run_dir(&key), &key[..10], about.trim(), &times, &out)? {
                println!("{} (and .svg)", png.display());
            }
            Ok(())
        }),
        Command::Cancel { study, keys } => with_writer(&db, |d| {
            let n = d
                .cancel(study.as_deref(), &keys)
                .map_err(|e| e.to_string())?;
            // Jobs whose attempt Slurm holds end too: their tasks are cancelled (they
            // checkpoint on Slurm's SIGTERM) and the jobs stay cancelled.
            let tasks = d
                .cancel_slurm_running(study.as_deref(), &keys)
                .map_err(|e| e.to_string())?;
            if !tasks.is_empty() {
                orchestrator::exec::slurm::cli::scancel(&tasks)?;
                println!("cancelled Slurm tasks {}", tasks.join(", "));
            }
            println!("cancelled {} jobs", n + tasks.len());
            Ok(())
        }),
        Command::Retry { study, keys } => with_writer(&db, |d| {
            let (n, ended) = d
                .retry(study.as_deref(), &keys)
                .map_err(|e| e.to_string())?;
            // Their results are in the database; the retry starts them afresh.
            for key in &ended {
                rundir::RunDir(d.run_dir(key)).clear_for_fresh_start();
            }
            println!("re-queued {n} jobs");
            Ok(())
        }),
        Command::Verify { cases, json, list } => verify(cases, json, list),
        Command::Example { n, t_end, json } => example::run(n, t_end, json),
        Command::Simulate {
            scene,
            mode,
            sets,
            cycles,
            series,
            list_params,
            threads,
        } => {
            if threads == 0 {
                return bad_input("--threads must be at least 1");
            }
            match orchestrator::exec::runone::job_pool(threads) {
                Ok(pool) => pool.install(|| {
                    simulate::run(simulate::SimulateArgs {
                        scene,
                        mode,
                        sets,
                        cycles,
                        series,
                        list: list_params,
                    })
                }),
                Err(e) => bad_input(&e),
            }
        }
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

/// `reports/` beside the database, where `report` and `plot-field` write by default (as
/// run output goes to `runs/` beside it).
fn reports_beside(db: &Path) -> PathBuf {
    db.parent()
        .filter(|p| !p.as_os_str().is_empty())
        .map_or_else(|| PathBuf::from("reports"), |p| p.join("reports"))
}

/// A `--where` expression parsed, or the exit of a command given a bad one.
fn parse_filter(text: Option<&str>) -> Result<Option<Filter>, ExitCode> {
    text.map(Filter::parse)
        .transpose()
        .map_err(|e| bad_input(&format!("--where: {e}")))
}

/// `export --csv`: the table to a file (with its `columns.json` beside it) or to stdout.
fn export_csv(
    d: &db::Db,
    studies: &[String],
    filter: Option<&Filter>,
    output: Option<&Path>,
) -> Result<(), String> {
    let table = export::table(d, studies, filter)?;
    match output {
        Some(p) => {
            solver::checkpoint::write_atomically(p, table.csv.as_bytes())
                .map_err(|e| e.to_string())?;
            // `ch4.csv` → `ch4.columns.json`: exports side by side keep their own.
            let columns = p.with_extension("columns.json");
            solver::checkpoint::write_atomically(&columns, table.columns_json().as_bytes())
                .map_err(|e| e.to_string())?;
            say(&format!(
                "{} rows to {} (columns: {})",
                table.rows,
                p.display(),
                columns.display()
            ));
        }
        None => print!("{}", table.csv),
    }
    Ok(())
}

fn bad_input(msg: &str) -> ExitCode {
    say(&format!("jellybatch: {msg}"));
    ExitCode::from(2)
}

fn outcome(r: Result<(), String>) -> ExitCode {
    match r {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            say(&format!("jellybatch: {e}"));
            ExitCode::FAILURE
        }
    }
}

fn with_reader(path: &Path, f: impl FnOnce(&db::Db) -> Result<(), String>) -> ExitCode {
    outcome(
        db::Db::open_read_only(path)
            .map_err(|e| e.to_string())
            .and_then(|d| f(&d)),
    )
}

/// [`with_reader`] for a command that selects jobs with `--where`: a name no job has is
/// bad input (exit 2), like a syntax error.
fn with_selection(path: &Path, f: impl FnOnce(&db::Db) -> Result<(), String>) -> ExitCode {
    match db::Db::open_read_only(path)
        .map_err(|e| e.to_string())
        .and_then(|d| f(&d))
    {
        Err(e) if e.starts_with(orchestrator::output::select::UNKNOWN_NAME) => bad_input(&e),
        r => outcome(r),
    }
}

fn with_writer(path: &Path, f: impl FnOnce(&mut db::Db) -> Result<(), String>) -> ExitCode {
    outcome(
        db::Db::open(path)
            .map_err(|e| e.to_string())
            .and_then(|mut d| f(&mut d)),
    )
}

fn submit(
    db_path: &Path,
    files: &[PathBuf],
    profile: Option<&str>,
    opts: db::SubmitOptions,
) -> ExitCode {
    // Every file is checked before the database is opened: one bad file changes nothing.
    let mut studies = Vec::new();
    for f in files {
        match study::load_profile(f, profile) {
            Ok(s) => studies.push(s),
            Err(e) => return bad_input(&e.to_string()),
        }
    }
    let mut names = std::collections::HashSet::new();
    for s in &studies {
        if !names.insert(s.name.clone()) {
            return bad_input(&format!(
                "{}: study name `{}` is used by two of the files given",
                s.path.display(),
                s.name
            ));
        }
    }
    with_writer(db_path, |d| {
        for s in &studies {
            let r = d.submit_with(s, opts).map_err(|e| e.to_string())?;
            println!(
                "{}: {} jobs ({} new, {} already in the database, {} of them finished)",
                s.name,
                s.jobs.len(),
                r.new,
                r.existing,
                r.finished
            );
            for line in orchestrator::output::submitted::edit_lines(&s.name, &r) {
                println!("  {line}");
            }
        }
        Ok(())
    })
}

/// Checks jobs' memory against Slurm's nodes (of `partition`, or all), not this machine.
fn bound_memory_by_slurm(partition: Option<&str>) -> Result<(), ExitCode> {
    match orchestrator::exec::slurm::memory_bound(partition) {
        Ok(b) => {
            orchestrator::scene::run_jobs_on(b);
            Ok(())
        }
        Err(e) => Err(bad_input(&format!(
            "--executor slurm: cannot read the memory of Slurm's nodes: {e}"
        ))),
    }
}

fn run(db_path: &Path, a: RunArgs) -> ExitCode {
    let positive = a.heartbeat.is_finite() && a.heartbeat > 0.0;
    if a.jobs == 0 || a.cores == 0 || !positive || !(a.grace.is_finite() && a.grace >= 0.0) {
        return bad_input(
            "--jobs and --cores must be at least 1, --heartbeat positive, --grace non-negative",
        );
    }
    let executor = match a.executor.as_str() {
        "local" => supervisor::Executor::Local,
        "slurm" => match a.slurm.options() {
            Ok(o) => supervisor::Executor::Slurm(o),
            Err(e) => return bad_input(&e),
        },
        other => {
            return bad_input(&format!(
                "--executor: `{other}` is not an executor; use local or slurm"
            ))
        }
    };
    if executor == supervisor::Executor::Local && a.slurm.any() {
        return bad_input("--partition, --account, --qos, --time, --cpus-per-task, --mem, --signal-seconds, --max-losses and --sbatch-arg need --executor slurm");
    }
    if let supervisor::Executor::Slurm(o) = &executor {
        // Where sinfo cannot tell (a partition that does not exist: the preflight says so in
        // Slurm's words), jobs stay checked against this machine.
        if let Ok(b) = orchestrator::exec::slurm::memory_bound(o.partition.as_deref()) {
            orchestrator::scene::run_jobs_on(b);
        }
    }
    if !db_path.exists() {
        // An empty database made here would only hide a wrong --db or directory.
        return bad_input(&format!(
            "run: no job database at {} (submit a study first: jellybatch submit FILE, or pass --db)",
            db_path.display()
        ));
    }
    let exe = match std::env::current_exe() {
        Ok(e) => e,
        Err(e) => return bad_input(&format!("cannot find my own executable: {e}")),
    };
    let opts = supervisor::RunOptions {
        db: db_path.to_path_buf(),
        jobs: a.jobs,
        heartbeat: std::time::Duration::from_secs_f64(a.heartbeat),
        grace: std::time::Duration::from_secs_f64(a.grace),
        max_attempts: a.max_attempts,
        exe,
        cores: a.cores,
        executor,
    };
    match supervisor::run(opts) {
        Ok(summary) => {
            let parts: Vec<String> = summary
                .outcomes
                .iter()
                .map(|(k, n)| format!("{n} {k}"))
                .collect();
            let jobs: usize = summary.jobs.iter().map(|(_, n)| n).sum();
            let job_parts: Vec<String> = summary
                .jobs
                .iter()
                .map(|(k, n)| format!("{n} {k}"))
                .collect();
            say(&format!(
                "jellybatch run: {jobs} jobs{}; {} attempts{}{}",
                if job_parts.is_empty() {
                    String::new()
                } else {
                    format!(": {}", job_parts.join(", "))
                },
                summary.started,
                if parts.is_empty() {
                    String::new()
                } else {
                    format!(": {}", parts.join(", "))
                },
                if summary.left_in_slurm > 0 {
                    format!(
                        " (stopped; {} tasks run on in Slurm: `jellybatch run --executor slurm` follows them)",
                        summary.left_in_slurm
                    )
                } else if summary.interrupted {
                    " (interrupted; `jellybatch run` resumes)".to_string()
                } else {
                    String::new()
                }
            ));
            if summary.unsuccessful > 0 {
                say(&format!(
                    "jellybatch run: {} of the jobs it ran did not succeed (failed or diverged; `jellybatch status` says why)",
                    summary.unsuccessful
                ));
            }
            if summary.interrupted {
                ExitCode::from(EXIT_INTERRUPTED_RUN)
            } else if summary.unsuccessful > 0 {
                ExitCode::from(EXIT_JOBS_FAILED)
            } else {
                ExitCode::SUCCESS
            }
        }
        Err(supervisor::RunError::Refused(e)) => bad_input(&format!("run: {e}")),
        Err(e) => {
            say(&format!("jellybatch run: {e}"));
            ExitCode::FAILURE
        }
    }
}
