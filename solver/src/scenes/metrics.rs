//! The swimming figures both bells report per cycle, defined once: the cost of transport
//! and the Strouhal number (seed eqs. 3.3.2–3.3.4 and ch. 5.3).

/// Below this distance (in bell lengths) a cycle has carried the bell nowhere, and energy
/// per distance is not a figure.
const MIN_DISTANCE: f64 = 1e-12;

/// Cost of transport: what was `spent` per unit of `travelled` distance; none when the
/// bell travelled no distance.
///
/// What counts as spent is the chapter's: ch. 3 divides the mean power input of a pulse
/// (eq. 3.3.4), ch. 5 the work of a pulse. What counts as travelled is the caller's too:
/// the 2D bell passes its forward distance (a bell driven far off resonance drifts back,
/// and Fig. 3.19 plots swimming bells only), the 3D bell the distance either way (the
/// Re = 5 bell of Fig. 5.8 barely moves, and the seed still plots its cost).
pub fn cost_of_transport(spent: f64, travelled: f64) -> Option<f64> {
    (travelled > MIN_DISTANCE).then(|| spent / travelled)
}

/// Strouhal number `St = f A / U` (eq. 3.3.2) of a bell driven at `frequency` with stroke
/// `amplitude` swimming at `speed`; none unless it swims forward.
pub fn strouhal(frequency: f64, amplitude: f64, speed: f64) -> Option<f64> {
    (speed > 0.0).then(|| frequency * amplitude / speed)
}

/// `1 / St = U / (f A)`, which stays finite where a bell does not swim; none without a
/// stroke.
pub fn inverse_strouhal(frequency: f64, amplitude: f64, speed: f64) -> Option<f64> {
    (amplitude > 0.0).then(|| speed / (frequency * amplitude))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn figures_are_defined_only_where_they_mean_something() {
        assert_eq!(cost_of_transport(2.0, 0.5), Some(4.0));
        assert_eq!(cost_of_transport(2.0, 0.0), None);
        assert_eq!(cost_of_transport(2.0, -0.5), None);
        assert_eq!(strouhal(1.0, 0.3, 0.6), Some(0.5));
        assert_eq!(strouhal(1.0, 0.3, -0.1), None);
        assert_eq!(inverse_strouhal(1.0, 0.3, 0.6), Some(2.0));
        assert_eq!(inverse_strouhal(1.0, 0.3, -0.6), Some(-2.0));
        assert_eq!(inverse_strouhal(1.0, 0.0, 0.6), None);
    }
}
