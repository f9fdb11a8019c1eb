//! What a user sets for their Slurm site (partition, account, QoS, time limit, CPUs,
//! memory, extra `sbatch` arguments), from `run`'s flags or a study's `[slurm]` table, and
//! how the values are read: time and memory in Slurm's own notations.

use serde::{Deserialize, Serialize};

/// Slurm options of a job's tasks; unset values fall back to the next source (flags, then
/// the study's table, then defaults from the job's cost and recorded memory).
#[derive(Clone, Debug, Default, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub struct SlurmOptions {
    /// `--partition`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub partition: Option<String>,
    /// `--account`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub account: Option<String>,
    /// `--qos`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub qos: Option<String>,
    /// `--time`, in minutes per task.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub time_minutes: Option<u64>,
    /// `--cpus-per-task`: the job's threads.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub cpus_per_task: Option<u32>,
    /// `--mem`, in MiB per task.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub mem_mb: Option<u64>,
    /// Seconds before the time limit at which a task is told to checkpoint and stop
    /// (`--signal=B:USR1@N`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub signal_seconds: Option<u64>,
    /// Losses of a job's task in a row, with no checkpoint in between, after which the job
    /// ends failed instead of being re-queued again.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub max_losses: Option<u32>,
    /// Further `sbatch` arguments, passed as they are.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub sbatch_args: Vec<String>,
}

/// Losses in a row without a checkpoint after which a job ends failed, unless `[slurm]
/// max_losses` says otherwise: one loss is bad luck (a preemption, a node), three in a
/// row before any checkpoint is a task that cannot reach one in its time limit.
pub const DEFAULT_MAX_LOSSES: u32 = 3;
/// The largest `max_losses` a study may set.
pub const MAX_LOSSES: u32 = 100;

/// CPUs per task at most (a sanity bound, not a site's).
pub const MAX_CPUS_PER_TASK: u32 = 1024;
/// The signal's lead, in seconds, within which a task must checkpoint: Slurm sends it up to
/// a minute late, so less than a minute could arrive after the limit.
pub const SIGNAL_SECONDS: std::ops::RangeInclusive<u64> = 60..=3600;

impl SlurmOptions {
    /// These options, with each unset value taken from `fallback`.
    pub fn or(&self, fallback: &SlurmOptions) -> SlurmOptions {
        SlurmOptions {
            partition: self
                .partition
                .clone()
                .or_else(|| fallback.partition.clone()),
            account: self.account.clone().or_else(|| fallback.account.clone()),
            qos: self.qos.clone().or_else(|| fallback.qos.clone()),
            time_minutes: self.time_minutes.or(fallback.time_minutes),
            cpus_per_task: self.cpus_per_task.or(fallback.cpus_per_task),
            mem_mb: self.mem_mb.or(fallback.mem_mb),
            signal_seconds: self.signal_seconds.or(fallback.signal_seconds),
            max_losses: self.max_losses.or(fallback.max_losses),
            sbatch_args: if self.sbatch_args.is_empty() {
                fallback.sbatch_args.clone()
            } else {
                self.sbatch_args.clone()
            },
        }
    }
}

/// A partition, account or QoS name: one word.
pub fn parse_name(v: &str) -> Result<String, String> {
    let v = v.trim();
    if v.is_empty() || v.len() > 256 || v.contains(|c: char| c.is_whitespace() || c == ',') {
        return Err(format!(
            "`{}` is not a Slurm name (one word, no commas)",
            short(v)
        ));
    }
    Ok(v.to_string())
}

/// A time limit in Slurm's notations — `minutes`, `minutes:seconds`, `hours:minutes:seconds`,
/// `days-hours`, `days-hours:minutes`, `days-hours:minutes:seconds` — as whole minutes
/// (seconds round up).
pub fn parse_time(v: &str) -> Result<u64, String> {
    let bad = || {
        format!(
            "`{}` is not a time limit (minutes, MM:SS, HH:MM:SS or D-HH:MM:SS)",
            short(v)
        )
    };
    let v = v.trim();
    let num = |s: &str| -> Result<u64, String> {
        if s.is_empty() || s.len() > 9 || !s.bytes().all(|b| b.is_ascii_digit()) {
            return Err(bad());
        }
        s.parse().map_err(|_| bad())
    };
    let (days, rest) = match v.split_once('-') {
        Some((d, r)) => (Some(num(d)?), r),
        None => (None, v),
    };
    let parts: Vec<u64> = rest.split(':').map(num).collect::<Result<_, _>>()?;
    let seconds = match (days, parts.as_slice()) {
        (None, [m]) => m * 60,
        (None, [m, s]) => m * 60 + s,
        (None, [h, m, s]) => h * 3600 + m * 60 + s,
        (Some(d), [h]) => d * 86400 + h * 3600,
        (Some(d), [h, m]) => d * 86400 + h * 3600 + m * 60,
        (Some(d), [h, m, s]) => d * 86400 + h * 3600 + m * 60 + s,
        _ => return Err(bad()),
    };
    let minutes = seconds.div_ceil(60);
    if minutes == 0 || minutes > 365 * 24 * 60 {
        return Err(format!(
            "`{}`: a time limit between 1 minute and 365 days",
            short(v)
        ));
    }
    Ok(minutes)
}

/// Memory in Slurm's notation (`4096` MiB, `512M`, `4G`, `1T`) as MiB.
pub fn parse_mem(v: &str) -> Result<u64, String> {
    let bad = || format!("`{}` is not an amount of memory (e.g. 4G, 512M)", short(v));
    let v = v.trim();
    let (digits, unit) = match v.char_indices().find(|(_, c)| !c.is_ascii_digit()) {
        Some((i, _)) => v.split_at(i),
        None => (v, ""),
    };
    if digits.is_empty() || digits.len() > 12 {
        return Err(bad());
    }
    let n: u64 = digits.parse().map_err(|_| bad())?;
    let mb = match unit.to_ascii_uppercase().as_str() {
        "" | "M" | "MB" => n,
        "G" | "GB" => n.saturating_mul(1024),
        "T" | "TB" => n.saturating_mul(1024 * 1024),
        "K" | "KB" => n.div_ceil(1024),
        _ => return Err(bad()),
    };
    if mb == 0 || mb > 1 << 30 {
        return Err(format!("`{}`: between 1M and 1024T", short(v)));
    }
    Ok(mb)
}

/// CPUs per task.
pub fn check_cpus(n: i64) -> Result<u32, String> {
    if (1..=MAX_CPUS_PER_TASK as i64).contains(&n) {
        Ok(n as u32)
    } else {
        Err(format!("{n}: between 1 and {MAX_CPUS_PER_TASK} CPUs"))
    }
}

/// The signal's lead.
pub fn check_signal_seconds(n: i64) -> Result<u64, String> {
    if n >= 0 && SIGNAL_SECONDS.contains(&(n as u64)) {
        Ok(n as u64)
    } else {
        Err(format!(
            "{n}: between {} and {} seconds (Slurm sends the signal up to a minute late)",
            SIGNAL_SECONDS.start(),
            SIGNAL_SECONDS.end()
        ))
    }
}

/// The loss cap.
pub fn check_max_losses(n: i64) -> Result<u32, String> {
    if (1..=MAX_LOSSES as i64).contains(&n) {
        Ok(n as u32)
    } else {
        Err(format!("{n}: between 1 and {MAX_LOSSES} losses"))
    }
}

/// An extra `sbatch` argument: options only, and none that jellybatch sets itself.
pub fn check_sbatch_arg(v: &str) -> Result<String, String> {
    const OWN: &[&str] = &[
        "--array",
        "--job-name",
        "-J",
        "--output",
        "-o",
        "--error",
        "-e",
        "--parsable",
        "--signal",
        "--requeue",
        "--no-requeue",
        "--wrap",
    ];
    if !v.starts_with('-') || v.len() > 1000 {
        return Err(format!(
            "`{}`: an sbatch option (-x or --xyz=...)",
            short(v)
        ));
    }
    let flag = v.split('=').next().unwrap_or(v);
    if OWN.contains(&flag) {
        return Err(format!("`{flag}` is set by jellybatch itself"));
    }
    Ok(v.to_string())
}

/// A value cut short for a message.
fn short(v: &str) -> String {
    if v.chars().count() > 40 {
        format!("{}…", v.chars().take(40).collect::<String>())
    } else {
        v.to_string()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn time_and_memory_read_like_sbatch() {
        assert_eq!(parse_time("90"), Ok(90));
        assert_eq!(parse_time("1:30"), Ok(2));
        assert_eq!(parse_time("02:00:00"), Ok(120));
        assert_eq!(parse_time("1-0"), Ok(1440));
        assert_eq!(parse_time("1-02:03"), Ok(1563));
        assert_eq!(parse_time("0-00:00:30"), Ok(1));
        for bad in ["", "0", "1h", "1:2:3:4", "-5", "1-", "a-1", "99999999999"] {
            assert!(parse_time(bad).is_err(), "{bad}");
        }
        assert_eq!(parse_mem("4096"), Ok(4096));
        assert_eq!(parse_mem("4G"), Ok(4096));
        assert_eq!(parse_mem("512m"), Ok(512));
        assert_eq!(parse_mem("1T"), Ok(1 << 20));
        for bad in ["", "G", "4X", "0", "-1", "4.5G"] {
            assert!(parse_mem(bad).is_err(), "{bad}");
        }
        assert!(parse_name("debug").is_ok());
        assert!(parse_name("a b").is_err() && parse_name("").is_err());
        assert!(check_sbatch_arg("--constraint=avx2").is_ok());
        assert!(check_sbatch_arg("--array=1-3").is_err());
        assert!(check_sbatch_arg("rm").is_err());
        assert!(check_cpus(0).is_err() && check_cpus(2) == Ok(2));
        assert!(check_signal_seconds(30).is_err() && check_signal_seconds(120) == Ok(120));
        assert!(check_max_losses(0).is_err() && check_max_losses(101).is_err());
        assert_eq!(check_max_losses(5), Ok(5));
    }

    #[test]
    fn flags_override_the_study_table_field_by_field() {
        let flags = SlurmOptions {
            partition: Some("gpu".into()),
            ..SlurmOptions::default()
        };
        let table = SlurmOptions {
            partition: Some("debug".into()),
            account: Some("lab".into()),
            sbatch_args: vec!["--constraint=avx2".into()],
            ..SlurmOptions::default()
        };
        let o = flags.or(&table);
        assert_eq!(o.partition.as_deref(), Some("gpu"));
        assert_eq!(o.account.as_deref(), Some("lab"));
        assert_eq!(o.sbatch_args, ["--constraint=avx2"]);
    }
}
