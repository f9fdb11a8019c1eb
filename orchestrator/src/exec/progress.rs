//! What `jellybatch run` shows while it works: a bar per running job and one for the
//! session on a terminal, plain timestamped lines otherwise (logs stay clean).

use crate::db::{Claim, Eta, Finish};
use indicatif::{MultiProgress, ProgressBar, ProgressDrawTarget, ProgressStyle};
use std::collections::HashMap;
use std::io::IsTerminal;
use std::time::Duration;

/// The progress display.
pub struct Display {
    bars: Option<(MultiProgress, ProgressBar)>,
    jobs: HashMap<i64, ProgressBar>,
    /// Jobs this run brought to an end (succeeded, diverged, failed).
    jobs_done: u64,
    last_line: std::time::Instant,
}

/// Key, scene, mode and the swept values (cut to a line's worth).
fn short(claim: &Claim) -> String {
    let spec = &claim.spec;
    let mut s = format!(
        "{} {} {} {}",
        &claim.key[..10],
        spec.scene,
        spec.mode,
        claim.labels
    );
    if s.chars().count() > 72 {
        s = s.chars().take(71).collect::<String>() + "…";
    }
    s.trim_end().to_string()
}

impl Display {
    /// Bars on a terminal, lines otherwise.
    pub fn new() -> Display {
        let bars = std::io::stderr().is_terminal().then(|| {
            let mp = MultiProgress::with_draw_target(ProgressDrawTarget::stderr());
            let total = mp.add(ProgressBar::new(0));
            total.set_style(
                ProgressStyle::with_template("{prefix:>12} {wide_bar} {pos}/{len} jobs done {msg}")
                    .expect("template is valid"),
            );
            total.set_prefix("session");
            (mp, total)
        });
        Display {
            bars,
            jobs: HashMap::new(),
            jobs_done: 0,
            last_line: std::time::Instant::now(),
        }
    }

    /// A message above the bars.
    pub fn line(&mut self, msg: &str) {
        let stamp = chrono_free_stamp();
        match &self.bars {
            Some((mp, _)) => {
                let _ = mp.println(format!("{stamp} {msg}"));
            }
            None => crate::platform::console::line(&format!("{stamp} {msg}")),
        }
    }

    /// An attempt started.
    pub fn started(&mut self, claim: &Claim, threads: usize) {
        let on = if threads > 1 {
            format!(", {threads} threads")
        } else {
            String::new()
        };
        let msg = format!(
            "start  {} (attempt {}, ~{:.0} s{on})",
            short(claim),
            claim.attempt_no,
            claim.cost_estimate
        );
        if let Some((mp, _)) = &self.bars {
            let bar = mp.add(ProgressBar::new(1000));
            bar.set_style(
                ProgressStyle::with_template(
                    "{prefix:>12} {bar:30} {percent:>3}% {elapsed_precise} eta {eta} {msg}",
                )
                .expect("template is valid"),
            );
            bar.set_prefix(claim.key[..10].to_string());
            bar.set_message(claim.labels.clone());
            bar.enable_steady_tick(Duration::from_millis(500));
            self.jobs.insert(claim.attempt_id, bar);
        }
        self.line(&msg);
    }

    /// An attempt ended; `job_ended`: its job reached its end (no retry, no resume
    /// follows).
    pub fn finished(
        &mut self,
        claim: &Claim,
        label: &str,
        finish: &Finish,
        took: Duration,
        job_ended: bool,
    ) {
        if job_ended {
            self.jobs_done += 1;
        }
        if let Some(bar) = self.jobs.remove(&claim.attempt_id) {
            bar.finish_and_clear();
        }
        if let Some((_, total)) = &self.bars {
            total.set_position(self.jobs_done);
        }
        let why = match finish {
            Finish::Result(r) => r
                .reason
                .clone()
                .map(|r| format!(": {r}"))
                .unwrap_or_default(),
            Finish::Failed(w) => format!(": {}", w.lines().next().unwrap_or("")),
            _ => String::new(),
        };
        self.line(&format!(
            "{label:<6} {} after {:.1} s{why}",
            short(claim),
            took.as_secs_f64()
        ));
    }

    /// Periodic update with each running attempt's progress, and the jobs left with the
    /// wall time they need at the speed the running jobs show (as `status` says it).
    pub fn tick(&mut self, running: &[(&Claim, f64)], eta: &Eta) {
        let left = eta.jobs_left;
        let eta = format!(
            "{left} jobs left, about {}",
            crate::model::number::human(eta.wall_seconds)
        );
        match &self.bars {
            Some((_, total)) => {
                // Jobs done of those this run has done or has left.
                total.set_length(self.jobs_done + left.max(0) as u64);
                total.set_position(self.jobs_done);
                total.set_message(eta);
                for (c, p) in running {
                    if let Some(bar) = self.jobs.get(&c.attempt_id) {
                        bar.set_position((p * 1000.0) as u64);
                    }
                }
            }
            None => {
                // Logs get a progress line every half minute, not every heartbeat.
                if !running.is_empty() && self.last_line.elapsed() >= Duration::from_secs(30) {
                    self.last_line = std::time::Instant::now();
                    let parts: Vec<String> = running
                        .iter()
                        .map(|(c, p)| format!("{} {:.0}%", &c.key[..10], p * 100.0))
                        .collect();
                    self.line(&format!("running {}; {eta}", parts.join(", ")));
                }
            }
        }
    }

    /// The terminal went away: no more bars, and lines only where stderr still goes.
    pub fn terminal_gone(&mut self) {
        if let Some((mp, _)) = self.bars.take() {
            mp.set_draw_target(ProgressDrawTarget::hidden());
        }
        self.jobs.clear();
    }

    /// Clears the bars.
    pub fn done(&mut self) {
        if let Some((_, total)) = &self.bars {
            total.finish_and_clear();
        }
    }
}

impl Default for Display {
    fn default() -> Self {
        Self::new()
    }
}

/// UTC `HH:MM:SS`, without a date-time crate.
fn chrono_free_stamp() -> String {
    let t = crate::db::now() as u64;
    let s = t % 86_400;
    format!("{:02}:{:02}:{:02}", s / 3600, (s / 60) % 60, s % 60)
}
