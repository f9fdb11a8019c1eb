//! What the user reads: [`status`] of the queue, [`plan`] (cost before running),
//! [`report`] (tables, charts, ladders, maps) and [`export`] (CSV). Nothing here writes to
//! the database.

pub mod export;
pub mod plan;
pub mod report;
pub mod status;
