//! The batch script of a job array and its `sbatch` arguments. Task `i` runs
//! `jellybatch run-one` on line `i + 1` of the array's manifest (one run directory per
//! line), passes Slurm's signals on to it so it checkpoints, and records its exit code in
//! the run directory, where the supervisor reads it (Slurm without accounting keeps none).

use std::path::Path;

/// The options of one array, every value decided.
#[derive(Clone, Debug, PartialEq)]
pub struct ArrayOptions {
    /// `--partition`, `--account`, `--qos` where set.
    pub partition: Option<String>,
    /// See `partition`.
    pub account: Option<String>,
    /// See `partition`.
    pub qos: Option<String>,
    /// Minutes per task.
    pub time_minutes: u64,
    /// CPUs per task: the job's threads.
    pub cpus_per_task: u32,
    /// MiB per task.
    pub mem_mb: u64,
    /// Seconds before the limit at which a task is told to checkpoint and stop.
    pub signal_seconds: u64,
    /// Passed as they are.
    pub extra: Vec<String>,
}

/// `s` quoted for the shell.
fn quote(s: &str) -> String {
    format!("'{}'", s.replace('\'', r"'\''"))
}

/// The batch script for run directories listed in `manifest`, run by `exe`.
pub fn batch_script(exe: &Path, manifest: &Path) -> String {
    format!(
        r#"#!/bin/bash
# jellybatch: each task of this array runs one attempt of one job (`jellybatch run-one`).
set -u
dir=$(sed -n "$((SLURM_ARRAY_TASK_ID + 1))p" {manifest})
if [ -z "$dir" ]; then
    echo "jellybatch: no run directory for task $SLURM_ARRAY_TASK_ID" >&2
    exit 2
fi
{exe} run-one "$dir" --threads "${{SLURM_CPUS_PER_TASK:-1}}" &
child=$!
# The time limit's warning (--signal=B:USR1) and scancel's TERM reach this shell: pass them
# on, so that the attempt checkpoints and exits 75 (interrupted, resumable).
trap 'kill -TERM "$child" 2>/dev/null' USR1 TERM INT
while kill -0 "$child" 2>/dev/null; do wait "$child"; done
wait "$child"
code=$?
printf '%s\n' "$code" > "$dir/exit-code.tmp" && mv -f "$dir/exit-code.tmp" "$dir/exit-code"
exit "$code"
"#,
        manifest = quote(&manifest.display().to_string()),
        exe = quote(&exe.display().to_string()),
    )
}

/// `sbatch`'s arguments for an array of `tasks` tasks named `name`, at most `throttle`
/// running at once, its output files in `out_dir`.
pub fn sbatch_args(
    o: &ArrayOptions,
    name: &str,
    tasks: usize,
    throttle: usize,
    out_dir: &Path,
    script: &Path,
) -> Vec<String> {
    let mut a = vec![format!("--job-name={name}")];
    a.push(format!(
        "--array=0-{}%{}",
        tasks.saturating_sub(1),
        throttle.max(1)
    ));
    a.extend(site_args(o));
    a.push(format!(
        "--output={}",
        out_dir.join("slurm-%A_%a.out").display()
    ));
    a.push(script.display().to_string());
    a
}

/// The arguments that say what a task needs and where it may run (also what
/// `sbatch --test-only` checks before anything is submitted).
pub fn site_args(o: &ArrayOptions) -> Vec<String> {
    let mut a = Vec::new();
    for (flag, v) in [
        ("--partition", &o.partition),
        ("--account", &o.account),
        ("--qos", &o.qos),
    ] {
        if let Some(v) = v {
            a.push(format!("{flag}={v}"));
        }
    }
    a.push(format!("--time={}", o.time_minutes));
    a.push(format!("--cpus-per-task={}", o.cpus_per_task));
    a.push(format!("--mem={}M", o.mem_mb));
    a.push(format!("--signal=B:USR1@{}", o.signal_seconds));
    // The supervisor re-queues an interrupted job as a new attempt in a new task; Slurm
    // requeueing the same task would run it twice under one attempt.
    a.push("--no-requeue".into());
    a.push("--kill-on-invalid-dep=yes".into());
    a.extend(o.extra.iter().cloned());
    a
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_script_quotes_paths_and_the_arguments_carry_every_option() {
        let s = batch_script(Path::new("/opt/it's/jellybatch"), Path::new("/r/m.txt"));
        assert!(s.contains(r"'/opt/it'\''s/jellybatch' run-one"));
        assert!(s.contains("sed -n \"$((SLURM_ARRAY_TASK_ID + 1))p\" '/r/m.txt'"));
        let o = ArrayOptions {
            partition: Some("debug".into()),
            account: None,
            qos: Some("low".into()),
            time_minutes: 90,
            cpus_per_task: 2,
            mem_mb: 512,
            signal_seconds: 120,
            extra: vec!["--constraint=avx2".into()],
        };
        let a = sbatch_args(
            &o,
            "jb-1-s3",
            5,
            2,
            Path::new("/r/slurm"),
            Path::new("/r/s.sh"),
        );
        for want in [
            "--job-name=jb-1-s3",
            "--array=0-4%2",
            "--partition=debug",
            "--qos=low",
            "--time=90",
            "--cpus-per-task=2",
            "--mem=512M",
            "--signal=B:USR1@120",
            "--no-requeue",
            "--constraint=avx2",
            "--output=/r/slurm/slurm-%A_%a.out",
        ] {
            assert!(a.iter().any(|x| x == want), "{want} in {a:?}");
        }
        assert_eq!(a.last().map(String::as_str), Some("/r/s.sh"));
        assert!(!a.iter().any(|x| x.starts_with("--account")));
    }
}
