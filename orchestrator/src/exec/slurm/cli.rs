//! Slurm's commands as the executor uses them: `sbatch` (and `--test-only`), `squeue`,
//! `sacct` or `scontrol` for a finished task's state, `scancel`. Each runs to completion
//! (milliseconds on a healthy controller); a failure carries the command's own message.

use std::process::Command;

/// A task Slurm still holds.
#[derive(Clone, Debug, PartialEq)]
pub struct Queued {
    /// `ARRAYID_INDEX`.
    pub task: String,
    /// The array's job name.
    pub name: String,
    /// `PENDING`, `RUNNING`, `COMPLETING`, …
    pub state: String,
}

/// How a task that left the queue ended, as far as Slurm still knows.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Ended {
    /// `COMPLETED`, `FAILED`, `CANCELLED`, `TIMEOUT`, `OUT_OF_MEMORY`, `PREEMPTED`, …
    pub state: Option<String>,
    /// The batch script's exit code.
    pub exit_code: Option<i32>,
    /// Whether it ever started running, where Slurm says.
    pub started: Option<bool>,
}

fn run(program: &str, args: &[String]) -> Result<String, String> {
    let out = Command::new(program)
        .args(args)
        .output()
        .map_err(|e| format!("{program}: {e} (is Slurm installed and on PATH?)"))?;
    if out.status.success() {
        Ok(String::from_utf8_lossy(&out.stdout).into_owned())
    } else {
        let err = String::from_utf8_lossy(&out.stderr);
        let err = err.trim();
        Err(format!(
            "{program} failed ({}): {}",
            out.status,
            if err.is_empty() { "no message" } else { err }
        ))
    }
}

/// Submits a batch script; returns the array's job id.
pub fn sbatch(args: &[String]) -> Result<String, String> {
    let mut a = vec!["--parsable".to_string()];
    a.extend_from_slice(args);
    let out = run("sbatch", &a)?;
    // `--parsable` prints `jobid` or `jobid;cluster`.
    let id = out.trim().split(';').next().unwrap_or("").to_string();
    if id.is_empty() || !id.bytes().all(|b| b.is_ascii_digit()) {
        return Err(format!("sbatch printed no job id: `{}`", out.trim()));
    }
    Ok(id)
}

/// Asks Slurm whether it would accept a job with these options, without submitting one.
pub fn sbatch_test_only(args: &[String]) -> Result<(), String> {
    let mut a = vec!["--test-only".to_string()];
    a.extend_from_slice(args);
    a.push("--wrap=true".to_string());
    run("sbatch", &a).map(drop)
}

/// The tasks of the arrays named `names` that Slurm still holds.
pub fn squeue(names: &[String]) -> Result<Vec<Queued>, String> {
    if names.is_empty() {
        return Ok(Vec::new());
    }
    let out = run(
        "squeue",
        &[
            "--noheader".into(),
            "--array".into(),
            "--format=%i|%j|%T".into(),
            format!("--name={}", names.join(",")),
        ],
    )?;
    Ok(out
        .lines()
        .filter_map(|l| {
            let mut f = l.trim().split('|');
            Some(Queued {
                task: f.next()?.to_string(),
                name: f.next()?.to_string(),
                state: f.next()?.to_string(),
            })
        })
        .filter(|q| !q.task.is_empty())
        .collect())
}

/// How a task that left the queue ended: from accounting (`sacct`) where the cluster keeps
/// it, else from the controller's memory of recent jobs (`scontrol`, about five minutes).
pub fn ended(task: &str) -> Ended {
    if let Ok(out) = run(
        "sacct",
        &[
            "--noheader".into(),
            "--allocations".into(),
            "--parsable2".into(),
            "--format=State,ExitCode,Start".into(),
            format!("--jobs={task}"),
        ],
    ) {
        if let Some(line) = out.lines().find(|l| !l.trim().is_empty()) {
            let mut f = line.split('|');
            let state = f.next().map(|s| {
                // "CANCELLED by 0" → "CANCELLED".
                s.split_whitespace().next().unwrap_or("").to_string()
            });
            let exit_code = f
                .next()
                .and_then(|c| c.split(':').next())
                .and_then(|c| c.parse().ok());
            let started = f
                .next()
                .map(|t| !matches!(t.trim(), "Unknown" | "None" | ""));
            if state.as_deref().is_some_and(|s| !s.is_empty()) {
                return Ended {
                    state,
                    exit_code,
                    started,
                };
            }
        }
    }
    let Ok(out) = run(
        "scontrol",
        &[
            "--oneliner".into(),
            "show".into(),
            "job".into(),
            task.into(),
        ],
    ) else {
        return Ended::default();
    };
    let field = |name: &str| {
        out.split_whitespace()
            .find_map(|w| w.strip_prefix(name).map(str::to_string))
    };
    Ended {
        state: field("JobState="),
        exit_code: field("ExitCode=")
            .and_then(|c| c.split(':').next().map(str::to_string))
            .and_then(|c| c.parse().ok()),
        started: field("RunTime=").map(|t| t != "00:00:00"),
    }
}

/// The memory (MiB) of the largest node of `partition`, or of any partition, by `sinfo`
/// (its RealMemory).
pub fn node_memory_mb(partition: Option<&str>) -> Result<f64, String> {
    let mut args = vec![
        "--noheader".to_string(),
        "--Node".into(),
        "--format=%m".into(),
    ];
    if let Some(p) = partition {
        args.push(format!("--partition={p}"));
    }
    let out = run("sinfo", &args)?;
    largest_memory(&out).ok_or_else(|| match partition {
        Some(p) => format!("sinfo lists no node with a memory size in partition `{p}`"),
        None => "sinfo lists no node with a memory size".into(),
    })
}

/// The largest of `sinfo --format=%m`'s sizes (`64000`, or `64000+` for a range's least).
fn largest_memory(out: &str) -> Option<f64> {
    out.lines()
        .filter_map(|l| l.trim().trim_end_matches('+').parse::<f64>().ok())
        .filter(|m| *m > 0.0)
        .reduce(f64::max)
}

/// Cancels tasks (`ARRAYID_INDEX`); Slurm sends them SIGTERM, so they checkpoint.
pub fn scancel(tasks: &[String]) -> Result<(), String> {
    if tasks.is_empty() {
        return Ok(());
    }
    run("scancel", tasks).map(drop)
}

/// Whether Slurm's commands are here at all.
pub fn available() -> bool {
    Command::new("sbatch")
        .arg("--version")
        .output()
        .is_ok_and(|o| o.status.success())
}

#[cfg(test)]
mod tests {
    #[test]
    fn sinfo_memory_sizes_read_as_the_largest_node() {
        assert_eq!(
            super::largest_memory("64000\n128000+\n 2000\n"),
            Some(128000.0)
        );
        assert_eq!(super::largest_memory(""), None);
        assert_eq!(super::largest_memory("n/a\n0\n"), None);
    }
}
