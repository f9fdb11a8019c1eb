//! The binary's subcommands, one file per command or group of commands. This layer sits on
//! top of the stages: it may import every one of them, and none imports it.
//!
//! [`simulate`] and [`example`] run the solver directly, without a database.

pub mod example;
pub mod simulate;
