//! What the operating system tells us: a process's identity (pid, start time, host), so
//! that the database can tell a live claim from a dead one ([`proc`]); and a terminal that
//! may go away ([`console`]); which code this binary is ([`provenance`]).

pub mod console;
pub mod proc;
pub mod provenance;
