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

/// Seconds since the Unix epoch as UTC `2026-12-23 20:40:35Z`, without a date-time crate
/// (days to a civil date by Howard Hinnant's algorithm).
pub fn utc(ts: f64) -> String {
    let t = ts.max(0.0) as i64;
    let (days, secs) = (t.div_euclid(86_400), t.rem_euclid(86_400));
    let z = days + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z - era * 146_097;
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let day = doy - (153 * mp + 2) / 5 + 1;
    let month = if mp < 10 { mp + 3 } else { mp - 9 };
    let year = yoe + era * 400 + i64::from(month <= 2);
    format!(
        "{year:04}-{month:02}-{day:02} {:02}:{:02}:{:02}Z",
        secs / 3600,
        (secs / 60) % 60,
        secs % 60
    )
}

#[cfg(test)]
mod tests {
    #[test]
    fn utc_dates() {
        assert_eq!(super::utc(0.0), "1970-01-01 00:00:00Z");
        assert_eq!(super::utc(951_782_400.0), "2000-02-29 00:00:00Z");
        assert_eq!(super::utc(1_798_058_435.0), "2026-12-23 20:40:35Z");
    }
}
