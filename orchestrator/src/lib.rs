//! jellybatch: parameter studies of swimming jellyfish on a small machine.
//!
//! Data flow: a study file ([`study`]) expands into jobs ([`jobspec`]) that [`db`] keeps;
//! [`supervisor`] claims them and runs each attempt as a child ([`runone`]) that writes
//! only to its run directory ([`rundir`]); results come back into the database, and
//! [`status`], [`export`] and [`report`] read them.

pub mod chart;
pub mod db;
pub mod export;
pub mod fields;
pub mod jobspec;
pub mod ladder;
pub mod plan;
pub mod proc;
pub mod progress;
pub mod report;
pub mod rundir;
pub mod runone;
pub mod scene;
pub mod stability;
pub mod status;
pub mod study;
pub mod supervisor;
