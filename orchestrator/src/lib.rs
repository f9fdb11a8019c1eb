//! jellybatch: parameter studies of swimming jellyfish on a small machine.
//!
//! The modules are the stages of the data flow, each importing only from the ones above
//! it in this list (`tests/layout.rs` checks that the import graph has no circle):
//!
//! 1. [`model`] (plain data: a job's spec, numbers for people) and [`platform`] (a
//!    process's identity); [`scene`] (the solver's scenes behind one interface) and
//!    [`chart`] (figures from plain series) stand beside them.
//! 2. [`study`]: a study file, parsed and checked, expands into job specs.
//! 3. [`db`]: the SQLite job database keeps studies and jobs, hands out claims and takes
//!    results back, all in transactions.
//! 4. [`exec`]: the supervisor claims jobs and runs each attempt — a child process, or a
//!    task of a Slurm job array — that writes only to its run directory. [`analysis`]
//!    judges finished jobs (ladders, stability maps).
//! 5. [`output`]: status, plan, report and export read the database and the analyses.
//! 6. [`commands`]: the binary's subcommands, each a function that may call every stage
//!    above; `main.rs` only parses the command line and calls one.

pub mod analysis;
pub mod chart;
pub mod commands;
pub mod db;
pub mod exec;
pub mod model;
pub mod output;
pub mod platform;
pub mod scene;
pub mod study;
