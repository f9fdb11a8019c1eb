//! Running jobs: the [`supervisor`] claims queued jobs from the database and starts each
//! attempt as a child process ([`runone`]) that writes only to its run directory
//! ([`rundir`]: checkpoints, series, the result, field snapshots in [`fields`]); the
//! supervisor records the outcome and prints [`progress`].

pub mod fields;
pub mod progress;
pub mod rundir;
pub mod runone;
pub mod supervisor;
