//! The binary's subcommands, one file per command or group of commands: [`flags`] is the
//! command line as clap reads it, and each other file holds the body of its commands,
//! called by `main.rs` with the values parsed. This layer sits on top of the stages: it
//! may import every one of them, and none imports it.
//!
//! Studies go in with [`submit`] (after [`plan`] has priced them), run with [`run`], come
//! out through [`status`] and a job's log, [`export`] and [`report`] (with `recommend` and
//! `plot-field`), and are changed in [`queue`] (`cancel`, `retry`). [`simulate`],
//! [`verify`] and [`example`] run the solver directly, without a database. `exit` is how
//! every command ends.

pub mod example;
mod exit;
pub mod export;
pub mod flags;
pub mod plan;
pub mod queue;
pub mod report;
pub mod run;
pub mod simulate;
pub mod status;
pub mod submit;
pub mod verify;
