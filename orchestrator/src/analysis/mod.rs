//! Judging finished jobs: resolution ladders ([`ladder`]: error against the finest rung,
//! Richardson estimates, the recommended rung) and stability maps ([`stability`]). They
//! read job rows and the study's analysis tables, and hand plain results to `output`.

pub mod ladder;
pub mod stability;
