//! What the user reads: [`status`] of the queue, a job's [`log`], [`plan`] (cost before running),
//! [`report`] (tables, charts, ladders, maps; also as one [`html`] page), [`export`] (CSV) what [`submitted`]
//! did to an edited study, and the jobs a `--where` filter [`select`]s. Nothing here writes to
//! the database.

pub mod export;
pub mod html;
pub mod log;
pub mod plan;
pub mod report;
pub mod select;
pub mod status;
pub mod submitted;
