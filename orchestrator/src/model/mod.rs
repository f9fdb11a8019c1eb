//! The ground floor: plain data every stage shares, with no knowledge of files, the
//! database or the solver's runs. A job's spec ([`jobspec`]) is what a study expands into
//! and the database keeps; [`metric`] names what a report draws; [`number`] writes figures
//! for people; [`slurm`] is what a user sets for their cluster; [`filter`] is a `--where`
//! expression; [`quantity`] gives each column and axis its symbol and unit.

pub mod filter;
pub mod jobspec;
pub mod metric;
pub mod number;
pub mod quantity;
pub mod slurm;
