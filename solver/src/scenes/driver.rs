//! The run loop every scene job shares: advance in pieces of the scene's own size, look
//! at a stop request between pieces, take field snapshots on the scene's cadence, and
//! checkpoint when a wall-time interval has passed. A runner supplies only what it does
//! at those moments (an [`Observer`]); `run-one` and `simulate` drive both bells through
//! this one loop.
//!
//! The pieces never change the numbers: a job stepped in pieces of any size, or stopped,
//! checkpointed and resumed between them, ends with the same bits (the bells' resume tests).

use super::job::SceneJob;
use std::time::{Duration, Instant};

/// What a runner does at the loop's moments. Every method has a do-nothing default.
pub trait Observer {
    /// The error a hook may end the run with (a write that failed).
    type Error;

    /// Looked at before every piece: true stops the loop, the job left as it is (so the
    /// caller can checkpoint it).
    fn stop_requested(&mut self) -> bool {
        false
    }

    /// After every piece; `finished` once the run is over.
    fn progressed(&mut self, _job: &dyn SceneJob, _finished: bool) -> Result<(), Self::Error> {
        Ok(())
    }

    /// At the start and at every multiple of the scene's snapshot interval (only when the
    /// cadence asks for snapshots).
    fn snapshot(&mut self, _job: &dyn SceneJob) -> Result<(), Self::Error> {
        Ok(())
    }

    /// When the cadence's checkpoint interval has passed since the last one.
    fn checkpoint(&mut self, _job: &dyn SceneJob) -> Result<(), Self::Error> {
        Ok(())
    }
}

/// How often the loop calls the observer's snapshot and checkpoint hooks.
#[derive(Clone, Copy, Debug, Default)]
pub struct Cadence {
    /// Field snapshots at the scene's interval; without them the pieces are not cut at
    /// snapshot steps.
    pub snapshots: bool,
    /// Wall time between checkpoints; none without.
    pub checkpoint_every: Option<Duration>,
}

/// How the loop ended.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Ended {
    /// The run is over (completed or diverged: the job's report says which).
    Finished,
    /// The observer asked to stop; the job can be checkpointed and resumed.
    Stopped,
}

/// Runs `job` to its end or until the observer stops it.
pub fn drive<O: Observer>(
    job: &mut dyn SceneJob,
    cadence: Cadence,
    observer: &mut O,
) -> Result<Ended, O::Error> {
    let piece = job.check_interval();
    let snap_every = job.snapshot_interval();
    let at_snapshot =
        |job: &dyn SceneJob| cadence.snapshots && job.steps().0.is_multiple_of(snap_every);
    if at_snapshot(job) {
        observer.snapshot(job)?;
    }
    let mut last_checkpoint = Instant::now();
    loop {
        if observer.stop_requested() {
            return Ok(Ended::Stopped);
        }
        let steps = if cadence.snapshots {
            piece.min(snap_every - job.steps().0 % snap_every)
        } else {
            piece
        };
        let finished = job.advance(steps);
        if at_snapshot(job) {
            observer.snapshot(job)?;
        }
        observer.progressed(job, finished)?;
        if finished {
            return Ok(Ended::Finished);
        }
        if cadence
            .checkpoint_every
            .is_some_and(|every| last_checkpoint.elapsed() >= every)
        {
            observer.checkpoint(job)?;
            last_checkpoint = Instant::now();
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scenes::prolate_bell::{BellRun, Mode, ProlateBell};

    fn tiny_job() -> BellRun {
        let sets = [
            ("cells_per_length", "16"),
            ("domain", "[2,2.5]"),
            ("f", "1.5"),
        ]
        .map(|(k, v)| (k.to_string(), v.to_string()));
        let p = ProlateBell::default().with_overrides(&sets).unwrap();
        BellRun::new(&p, Mode::Driven, 1.0).unwrap()
    }

    /// Records snapshot steps; stops before piece `stop_at` (counted from 1).
    struct Recorder {
        pieces: u64,
        stop_at: Option<u64>,
        snapshots: Vec<u64>,
    }

    impl Observer for Recorder {
        type Error = ();
        fn stop_requested(&mut self) -> bool {
            self.pieces += 1;
            self.stop_at == Some(self.pieces)
        }
        fn snapshot(&mut self, job: &dyn SceneJob) -> Result<(), ()> {
            self.snapshots.push(job.steps().0);
            Ok(())
        }
    }

    #[test]
    fn a_run_stopped_checkpointed_and_resumed_ends_with_the_same_bits() {
        let cadence = Cadence {
            snapshots: true,
            checkpoint_every: None,
        };
        let recorder = |stop_at| Recorder {
            pieces: 0,
            stop_at,
            snapshots: Vec::new(),
        };
        let mut whole = tiny_job();
        let mut seen = recorder(None);
        assert_eq!(drive(&mut whole, cadence, &mut seen), Ok(Ended::Finished));
        let every = whole.snapshot_interval();
        assert!(seen.snapshots.len() >= 4, "{:?}", seen.snapshots);
        assert!(seen.snapshots.iter().all(|s| s % every == 0));
        assert_eq!(seen.snapshots[0], 0);
        let (done, total) = SceneJob::steps(&whole);
        assert_eq!(done, total);

        let mut first = tiny_job();
        let mut stopper = recorder(Some(4));
        assert_eq!(drive(&mut first, cadence, &mut stopper), Ok(Ended::Stopped));
        let stopped_at = SceneJob::steps(&first).0;
        assert!(stopped_at > 0 && stopped_at < total);
        let dir = std::env::temp_dir().join(format!("jb-driver-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("checkpoint.bin");
        SceneJob::save_checkpoint(&first, &path).unwrap();
        let mut second = tiny_job();
        SceneJob::resume(&mut second, &path).unwrap();
        let mut rest = recorder(None);
        assert_eq!(drive(&mut second, cadence, &mut rest), Ok(Ended::Finished));
        std::fs::remove_dir_all(&dir).unwrap();
        // The snapshots of the two attempts are those of the whole run (the one at the
        // resume step is taken again).
        let mut both = stopper.snapshots.clone();
        both.extend(
            rest.snapshots
                .iter()
                .filter(|s| !stopper.snapshots.contains(s)),
        );
        assert_eq!(both, seen.snapshots);
        assert_eq!(second.series_rows(), whole.series_rows());
        assert_eq!(second.job_report().metrics, whole.job_report().metrics);
    }
}
