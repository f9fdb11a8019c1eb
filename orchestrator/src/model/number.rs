//! How numbers and durations are written for people: in tables, chart labels, plans and
//! progress lines.

/// A number in its shortest readable form: four decimals with trailing zeros cut between
/// 1e-3 and 1e4, else three significant digits in scientific notation.
pub fn fmt(x: f64) -> String {
    if x == 0.0 || (1e-3..1e4).contains(&x.abs()) {
        let s = format!("{x:.4}");
        s.trim_end_matches('0').trim_end_matches('.').to_string()
    } else {
        format!("{x:.3e}")
    }
}

/// Seconds as `1 h 05 min`, `3 min 20 s` or `12 s`.
pub fn human(s: f64) -> String {
    let s = s.max(0.0).round() as u64;
    if s >= 3600 {
        format!("{} h {:02} min", s / 3600, (s / 60) % 60)
    } else if s >= 60 {
        format!("{} min {:02} s", s / 60, s % 60)
    } else {
        format!("{s} s")
    }
}
