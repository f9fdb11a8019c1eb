//! The metric names a report draws, per mode, as values the report, the scenes' checks and
//! the tests share: a name spelled here once is the name the tests look for in a real
//! export (`tests/orchestrator_e2e.rs`), so renaming a solver field fails a test instead of
//! silently emptying a chart.

/// A metric drawn in a report: its name in the database, axis label, and whether it is
/// the reciprocal of the stored value.
pub struct Plotted {
    /// The metric's name (`{last}`: the job's last cycle).
    pub name: &'static str,
    /// Axis label.
    pub label: &'static str,
    /// Whether the chart draws the reciprocal.
    pub inverse: bool,
    /// Whether its values may span decades (a cost of transport where a bell barely
    /// moves): the chart takes a log axis when they do.
    pub spans_decades: bool,
}

const fn pl(name: &'static str, label: &'static str, inverse: bool) -> Plotted {
    Plotted {
        name,
        label,
        inverse,
        spans_decades: false,
    }
}

/// A cost of transport: it spans decades where a bell barely moves.
const fn cot(name: &'static str, label: &'static str) -> Plotted {
    Plotted {
        spans_decades: true,
        ..pl(name, label, false)
    }
}

const FREE_VIBRATION: [Plotted; 2] = [
    pl("vibration.natural_frequency", "natural frequency", false),
    pl(
        "vibration.amplitude_ratio",
        "amplitude ratio (2nd/1st swing)",
        false,
    ),
];
const SWIM: [Plotted; 5] = [
    pl("cycle{last}.mean_speed", "speed U, last cycle", false),
    cot("cycle{last}.cot", "COT (eq. 5.2.2), last cycle"),
    pl("cycle{last}.work", "work W (eq. 5.2.3), last cycle", false),
    pl(
        "cycle{last}.strouhal",
        "inverse Strouhal 1/St, last cycle",
        true,
    ),
    pl(
        "cycle{last}.contraction",
        "radial contraction, last cycle",
        false,
    ),
];
const TURN: [Plotted; 6] = [
    pl("turn_rate_deg", "turn per cycle (offset, deg)", false),
    pl(
        "turn_rate_mean_deg",
        "turn per cycle (cycle-mean offset, deg)",
        false,
    ),
    pl("tilt_rate_deg", "axis tilt per cycle (deg)", false),
    pl(
        "tilt_rate_mean_deg",
        "axis tilt per cycle (cycle-mean, deg)",
        false,
    ),
    pl(
        "cycle{last}.offset_end_deg",
        "offset angle at the end (deg)",
        false,
    ),
    pl("cycle{last}.mean_speed", "speed U, last cycle", false),
];
const DRIVEN: [Plotted; 6] = [
    pl("window.amplitude", "max amplitude D_s", false),
    pl("window.mean_speed", "mean forward speed U", false),
    pl("window.strouhal", "inverse Strouhal 1/St", true),
    pl("window.distance_per_pulse", "distance per pulse D", false),
    pl("window.power", "power input P_in", false),
    cot("window.cot", "cost of transport"),
];

/// What a report draws per mode. `{last}` stands for a job's last cycle (ch. 5 reads COT,
/// W and St over the 8th).
pub fn plotted(mode: &str) -> &'static [Plotted] {
    match mode {
        "free-vibration" => &FREE_VIBRATION,
        "swim" => &SWIM,
        "turn" => &TURN,
        _ => &DRIVEN,
    }
}

/// `name` with `{last}` replaced by the last cycle of a job of `cycles` cycles.
pub fn at_last_cycle(name: &str, cycles: f64) -> String {
    name.replace("{last}", &format!("{}", cycles.round() as u64))
}
