//! Sizes a scene's parameters may ask for, checked before anything is allocated: a box of
//! more cells than an array can index, or a step that would need more steps per cycle
//! than a night has, is a parameter error naming its key, not an abort in an allocator.
//! (Whether the machine at hand can hold a job is the runner's question: its memory.)

/// Cells along one axis at most.
pub const MAX_CELLS_PER_AXIS: f64 = 65_536.0;
/// Steps per driving cycle at most (the finest ch. 3 runs take about 3·10⁵).
pub const MAX_STEPS_PER_CYCLE: f64 = 1e8;
/// The smallest fraction of the stable step a job may ask for.
pub const MIN_DT_FRACTION: f64 = 1e-4;

/// Checks the cell counts of a box of `domain` lengths at `cells_per_length`.
pub fn check_box(domain: &[f64], cells_per_length: usize) -> Result<(), (&'static str, String)> {
    let n = cells_per_length as f64;
    let counts: Vec<f64> = domain.iter().map(|l| (l * n).round()).collect();
    if counts
        .iter()
        .all(|c| c.is_finite() && *c <= MAX_CELLS_PER_AXIS)
    {
        return Ok(());
    }
    let shown = counts
        .iter()
        .map(|c| format!("{c:.3e}"))
        .collect::<Vec<_>>()
        .join(" x ");
    // The usual culprit: a resolution typed with too many digits.
    let key = if n > MAX_CELLS_PER_AXIS / 16.0 {
        "cells_per_length"
    } else {
        "domain"
    };
    Err((
        key,
        format!("the grid would have {shown} cells; at most {MAX_CELLS_PER_AXIS} along an axis"),
    ))
}

/// Checks a fixed step `dt` (0: from the estimate, scaled by `dt_fraction`) against the
/// slowest cycle the job runs, of `frequency`.
pub fn check_step(dt: f64, dt_fraction: f64, frequency: f64) -> Result<(), (&'static str, String)> {
    if dt_fraction < MIN_DT_FRACTION {
        return Err((
            "dt_fraction",
            format!("at least {MIN_DT_FRACTION} of the stable step, got {dt_fraction:e}"),
        ));
    }
    if dt > 0.0 {
        let steps = 1.0 / (frequency * dt);
        if steps.is_nan() || steps > MAX_STEPS_PER_CYCLE {
            return Err((
                "dt",
                format!(
                    "{dt:e} would take {steps:.3e} steps per cycle; at most {MAX_STEPS_PER_CYCLE:e}"
                ),
            ));
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn absurd_sizes_name_their_key_and_the_size() {
        assert!(check_box(&[2.0, 2.5], 64).is_ok());
        let (k, why) = check_box(&[2.0, 2.5], 100_000).unwrap_err();
        assert_eq!(k, "cells_per_length");
        assert!(why.contains("2.000e5 x 2.500e5"), "{why}");
        let (k, why) = check_box(&[1e300, 1e300], 24).unwrap_err();
        assert_eq!(k, "domain");
        assert!(why.contains("2.400e301"), "{why}");
        assert!(check_box(&[f64::INFINITY, 1.0], 24).is_err());
        assert!(check_step(0.0, 0.5, 1.0).is_ok());
        assert!(check_step(1e-4, 1.0, 1.0).is_ok());
        let (k, why) = check_step(1e-300, 1.0, 1.0).unwrap_err();
        assert_eq!(k, "dt");
        assert!(why.contains("1.000e300 steps"), "{why}");
        assert_eq!(check_step(0.0, 1e-300, 1.0).unwrap_err().0, "dt_fraction");
    }
}
