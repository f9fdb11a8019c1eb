//! The `[slurm]` table: a study's Slurm options (what `run --executor slurm` flags do not
//! set), each value checked where it stands in the file.

use super::error::{Ctx, StudyError};
use crate::model::slurm::{self, SlurmOptions};
use std::collections::BTreeMap;
use toml::Spanned;

/// The keys of the table.
const KEYS: &[&str] = &[
    "partition",
    "account",
    "qos",
    "time",
    "cpus_per_task",
    "mem",
    "signal_seconds",
    "max_losses",
    "sbatch_args",
];

/// Reads the table.
pub(super) fn read(
    cx: &Ctx,
    table: &BTreeMap<Spanned<String>, Spanned<toml::Value>>,
) -> Result<SlurmOptions, StudyError> {
    let mut o = SlurmOptions::default();
    for (k, v) in table {
        let key = format!("slurm.{}", k.get_ref());
        let at = |reason: String| cx.err(v.span(), &key, reason);
        let text = || match v.get_ref() {
            toml::Value::String(s) => Ok(s.as_str()),
            other => Err(at(format!("must be a string, got {}", other.type_str()))),
        };
        let int = || match v.get_ref() {
            toml::Value::Integer(i) => Ok(*i),
            other => Err(at(format!("must be an integer, got {}", other.type_str()))),
        };
        match k.get_ref().as_str() {
            "partition" => o.partition = Some(slurm::parse_name(text()?).map_err(at)?),
            "account" => o.account = Some(slurm::parse_name(text()?).map_err(at)?),
            "qos" => o.qos = Some(slurm::parse_name(text()?).map_err(at)?),
            "time" => {
                let minutes = match v.get_ref() {
                    toml::Value::Integer(i) => slurm::parse_time(&i.to_string()),
                    toml::Value::String(s) => slurm::parse_time(s),
                    other => Err(format!(
                        "must be minutes or \"HH:MM:SS\", got {}",
                        other.type_str()
                    )),
                };
                o.time_minutes = Some(minutes.map_err(at)?);
            }
            "cpus_per_task" => o.cpus_per_task = Some(slurm::check_cpus(int()?).map_err(at)?),
            "mem" => {
                let mb = match v.get_ref() {
                    toml::Value::Integer(i) => slurm::parse_mem(&i.to_string()),
                    toml::Value::String(s) => slurm::parse_mem(s),
                    other => Err(format!(
                        "must be MiB or a string such as \"4G\", got {}",
                        other.type_str()
                    )),
                };
                o.mem_mb = Some(mb.map_err(at)?);
            }
            "signal_seconds" => {
                o.signal_seconds = Some(slurm::check_signal_seconds(int()?).map_err(at)?)
            }
            "max_losses" => o.max_losses = Some(slurm::check_max_losses(int()?).map_err(at)?),
            "sbatch_args" => {
                let toml::Value::Array(items) = v.get_ref() else {
                    return Err(at("must be an array of strings".into()));
                };
                for item in items {
                    let toml::Value::String(s) = item else {
                        return Err(at("must be an array of strings".into()));
                    };
                    o.sbatch_args.push(slurm::check_sbatch_arg(s).map_err(at)?);
                }
            }
            _ => {
                return Err(cx.err(
                    k.span(),
                    &key,
                    format!("unknown key; the [slurm] table takes: {}", KEYS.join(", ")),
                ))
            }
        }
    }
    Ok(o)
}
