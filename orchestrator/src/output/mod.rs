//! What the user reads: [`status`] of the queue, [`plan`] (cost before running),
//! [`report`] (tables, charts, ladders, maps), [`export`] (CSV) what [`submitted`]
//! did to an edited study, and the jobs a `--where` filter [`select`]s. Nothing here writes to
//! the database.

pub mod export;
pub mod plan;
pub mod report;
pub mod select;
pub mod status;
pub mod submitted;
