//! Running jobs: the [`supervisor`] (the dispatcher) claims queued jobs from the database
//! and hands each attempt to an executor — [`local`] child processes or [`slurm`] job
//! arrays — as `jellybatch run-one DIR` ([`runone`]), which writes only to its run
//! directory ([`rundir`]: checkpoints, series, the result, field snapshots in
//! [`fields`]); the supervisor records the outcome and prints [`progress`].

pub mod fields;
pub mod local;
pub mod progress;
pub mod rundir;
pub mod runone;
pub mod slurm;
pub mod supervisor;
