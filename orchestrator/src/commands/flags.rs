//! The command line: every subcommand's flags and help texts, as clap reads them. The
//! binary parses [`Cli`] and hands each [`Command`]'s values to its function in this
//! folder.

use clap::{Parser, Subcommand};
use std::path::PathBuf;

const EXAMPLES: &str = "Examples:
  jellybatch plan studies/ch4.toml                # the jobs a file would create, and their cost
  jellybatch submit --profile quick studies/ch4.toml  # the same sweeps, coarse (study ch4-quick)
  jellybatch run --jobs 2                         # run everything queued; Ctrl-C checkpoints
  jellybatch status                               # jobs by state, what runs, what failed
  jellybatch export --csv -o results/ch4.csv      # one row per job
  jellybatch report ch4-quick                     # table and charts in results/reports/
  jellybatch recommend ch3-ladder                 # the cheapest rung within the tolerance
  jellybatch plot-field 107c02bbb8 --time 1.5     # a job's vorticity snapshot";

/// The whole command line: the database, then one subcommand.
#[derive(Parser)]
#[command(
    name = "jellybatch",
    version,
    about = "Parameter studies of swimming jellyfish",
    after_help = EXAMPLES
)]
pub struct Cli {
    /// The job database (also JELLYBATCH_DB).
    #[arg(
        long,
        global = true,
        env = "JELLYBATCH_DB",
        default_value = "results/jellybatch.db"
    )]
    pub db: PathBuf,
    /// What to do.
    #[command(subcommand)]
    pub command: Command,
}

/// The subcommands and their values.
#[derive(Subcommand)]
pub enum Command {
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
    Run(RunArgs),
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
    Simulate(SimulateArgs),
}

/// `simulate`'s flags.
#[derive(clap::Args)]
pub struct SimulateArgs {
    /// The scene: ch3, ch4, ch5, ch6.
    pub scene: String,
    /// The experiment: free-vibration or driven (ch3; the default is free-vibration),
    /// swim (ch4, ch5), turn (ch6).
    #[arg(long)]
    pub mode: Option<String>,
    /// Override a scene parameter, `key=value` (repeatable; see --list-params).
    #[arg(long = "set", value_name = "KEY=VALUE")]
    pub sets: Vec<String>,
    /// Duration in cycles (driven: of 1/f; free vibration: of 1/f_ref).
    #[arg(long)]
    pub cycles: Option<f64>,
    /// Write the time series to this CSV file.
    #[arg(long)]
    pub series: Option<std::path::PathBuf>,
    /// Print the scene's parameters and their defaults as JSON and exit.
    #[arg(long)]
    pub list_params: bool,
    /// Threads for the run (3D scenes use them; the results do not depend on the
    /// number).
    #[arg(long, default_value_t = 1)]
    pub threads: usize,
}

/// `run`'s flags.
#[derive(clap::Args)]
pub struct RunArgs {
    /// Jobs at once (default: the machine's cores).
    #[arg(long, default_value_t = default_jobs())]
    pub jobs: usize,
    /// Heartbeat and progress interval, seconds.
    #[arg(long, default_value_t = 5.0)]
    pub heartbeat: f64,
    /// Seconds children get to checkpoint after an interrupt before they are killed.
    #[arg(long, default_value_t = 60.0)]
    pub grace: f64,
    /// Start at most this many attempts, then stop.
    #[arg(long)]
    pub max_attempts: Option<usize>,
    /// Cores the jobs may use in all (default: the machine's). A job that starts with
    /// nothing left queued behind it gets every core the running jobs leave idle, as
    /// threads; the others get one each.
    #[arg(long, default_value_t = default_jobs())]
    pub cores: usize,
    /// Where attempts run: local (child processes) or slurm (job arrays; the run
    /// directories must be on a filesystem the nodes share).
    #[arg(long, default_value = "local")]
    pub executor: String,
    /// The Slurm options.
    #[command(flatten)]
    pub slurm: SlurmFlags,
}

/// `run`'s Slurm options (with `--executor slurm`; they override a study's `[slurm]`).
#[derive(clap::Args, Debug, Default)]
pub struct SlurmFlags {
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
    /// Whether any Slurm option was given (they need `--executor slurm`).
    pub fn any(&self) -> bool {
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

    /// The options as the Slurm executor takes them, each checked; an error names its flag.
    pub fn options(&self) -> Result<crate::model::slurm::SlurmOptions, String> {
        use crate::model::slurm as s;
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

/// The machine's cores, the default of `--jobs` and `--cores`.
fn default_jobs() -> usize {
    std::thread::available_parallelism()
        .map(|n| n.get())
        .unwrap_or(1)
}
