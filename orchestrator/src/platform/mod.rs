//! What the operating system tells us: a process's identity (pid, start time, host), so
//! that the database can tell a live claim from a dead one.

pub mod proc;
