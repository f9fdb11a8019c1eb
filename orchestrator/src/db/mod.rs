//! The job database: studies, jobs, their dependencies, attempts, metrics and events in one
//! SQLite file (WAL; every write a short `BEGIN IMMEDIATE` transaction; never a transaction
//! held while a job runs). Readers (`status`, `report`, `export`) open it read-only.
//!
//! Layout: `store` (the file, schema, transactions, errors), `submit` (studies in),
//! `queue` (the claim protocol a supervisor speaks), `slurm` (submissions and tasks of
//! the Slurm executor) and `queries` (what readers ask).

mod queries;
mod queue;
#[cfg(test)]
mod scratch;
mod slurm;
mod store;
mod submit;

pub use queries::{AttemptDetail, AttemptSummary, Eta, JobRow, Provenance, StudyRow};
pub use queue::{Claim, Finish, SlurmLoss, StaleAttempt, Usage};
pub use slurm::SlurmTask;
pub use store::{now, Db, DbError, SCHEMA_VERSION};
pub use submit::{SubmitOptions, SubmitSummary};
