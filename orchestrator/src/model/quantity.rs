//! What each exported column and plotted axis is: its symbol in the seed, its unit and
//! one line of meaning. One unit system for every scene ([`UNIT_SYSTEM`]): lengths in `L`,
//! times in the seed's time unit `s` (a cycle lasts `1/f`), density `ρ = 1`; so a 3D
//! force is in `ρL⁴/s²`, a 2D one per unit depth in `ρL³/s²`.

/// The unit system, stated once (export's `columns.json`, the report's footer).
pub const UNIT_SYSTEM: &str = "lengths in L (the bell's diameter at rest: ch. 3 the prolate bell's 2a, ch. 4-6 the oblate bell's 2a_ex), times in the seed's time unit s (one cycle lasts 1/f), density rho = 1 (fluid and bell); 2D quantities are per unit depth";

/// A column or axis: symbol (the seed's, where it has one), unit, meaning.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Quantity {
    /// The seed's symbol, or the name in words.
    pub symbol: &'static str,
    /// The unit in the system of [`UNIT_SYSTEM`]; `1` for a pure number.
    pub unit: &'static str,
    /// What it is.
    pub meaning: &'static str,
}

const fn q(symbol: &'static str, unit: &'static str, meaning: &'static str) -> Quantity {
    Quantity {
        symbol,
        unit,
        meaning,
    }
}

/// A job parameter of `scene` (`ch3` … `ch6`) by name; `domain_x` and the like by their
/// array's name.
pub fn parameter(scene: &str, name: &str) -> Option<Quantity> {
    let two_d = scene == "ch3";
    let base = name
        .strip_suffix("_x")
        .or_else(|| name.strip_suffix("_y"))
        .or_else(|| name.strip_suffix("_z"))
        .unwrap_or(name);
    Some(match base {
        "f" => q("f", "1/s", "driving frequency (eq. 3.2.7)"),
        "frequency" => q("f", "1/s", "pulse frequency (Table 4.1)"),
        "f_ref" => q(
            "f_ref",
            "1/s",
            "reference frequency of the unit conversion (Table 3.1)",
        ),
        "re" => q("Re", "1", "Reynolds number rho f L^2 / mu (eq. 4.2.1)"),
        "re_ref" => q("Re_ref", "1", "Reynolds number at f_ref (Table 3.1)"),
        "ks_bar" => q(
            "k_s",
            "1",
            "spring stiffness, Table 3.1's nondimensional value",
        ),
        "kb_bar" => q(
            "k_b",
            "1",
            "beam stiffness, Table 3.1's nondimensional value",
        ),
        "f_mag_bar" => q(
            "F_Mag",
            "1",
            "driving force, Table 3.1's nondimensional value",
        ),
        "ks_scale" => q("k_s / k_s,ref", "1", "spring stiffness over Table 3.1's"),
        "kb_scale" => q("k_b / k_b,ref", "1", "beam stiffness over Table 3.1's"),
        "force_scale" => q("F_Mag / F_Mag,ref", "1", "driving force over Table 3.1's"),
        "mu_scale" => q("mu / mu_ref", "1", "viscosity over Table 3.1's"),
        "table_reading" => q("", "", "how Table 3.1's stiffnesses are read (model notes)"),
        "a" => q(
            "a",
            "L",
            "horizontal semi-axis of the prolate bell (eq. 3.2.1)",
        ),
        "b" => q(
            "b",
            "L",
            "vertical semi-axis of the prolate bell (eq. 3.2.1)",
        ),
        "d" => q("d", "L", "bell height cut below the centre (eq. 3.2.1)"),
        "squeeze" => q("", "1", "preferred contraction of the driven band"),
        "squeeze_start" => q("", "", "where the squeeze starts"),
        "drive_fraction" => q("", "1", "fraction of the bell driven (the lower quarter)"),
        "t_max" => q(
            "T_max",
            "rho L^2/s^2",
            "peak active tension, before tension_scale (eq. 4.2.6)",
        ),
        "tension_scale" => q(
            "",
            "1",
            "factor on T_max (the applied peak is T_max x tension_scale)",
        ),
        "eta_base" | "eta_top" => q(
            "eta",
            "rho L^2/s^2",
            "neo-Hookean shear modulus at the margin / top (eq. 4.2.4)",
        ),
        "kappa" => q(
            "kappa",
            "rho L^2/s^2",
            "bulk modulus of the volumetric penalty",
        ),
        "theta_s" | "theta_a" | "theta_r" => q(
            "theta",
            "1",
            "pulse shape of the active tension (eq. 4.2.7)",
        ),
        "tau_len" => q("tau", "s", "length of the tension pulse (Table 6.1)"),
        "t0" => q("t_0", "s", "start of the first pulse"),
        "beta_cutoff" => q("beta", "1", "margin band of the active tension"),
        "wave_travel" => q(
            "v",
            "s",
            "travel time of the tension wave around the margin (eq. 6.2.1)",
        ),
        "cells_per_length" => q("L/h", "1", "grid cells per L"),
        "domain" => q("", "L", "box size"),
        "center" if two_d => q("", "1", "bell position as a fraction of the box"),
        "center" => q("", "L", "bell apex position in the box"),
        "point_density" => q("", "1", "quadrature points per h along an element edge"),
        "ds_per_h" => q("ds/h", "1", "marker spacing over the grid spacing"),
        "dt" => q("dt", "s", "time step asked for (0: from dt_fraction)"),
        "dt_fraction" => q("", "1", "time step as a fraction of the stable estimate"),
        "adaptive_dt" => q("", "", "whether the step is re-estimated during the run"),
        "convection" => q("", "", "convection scheme of the fluid (centred or cui)"),
        "symmetry" => q("", "", "mirror planes of the box (none, half, quarter)"),
        "coupling" => q("", "", "fibre-fluid coupling (explicit or implicit)"),
        "dt_basis" => q(
            "",
            "",
            "what dt_fraction multiplies (the coupling's or the explicit stable step)",
        ),
        "samples_per_cycle" => q("", "1", "time-series rows per cycle"),
        "wave_periodic" => q(
            "",
            "",
            "each margin point runs its own periodic activation (ch. 6)",
        ),
        "reestimate_radius" => q(
            "",
            "h",
            "re-estimate the step once the margin moved this far",
        ),
        "shape.a_ex" => q("a_ex", "L", "exumbrellar horizontal semi-axis (Table 4.1)"),
        "shape.a_sub" => q(
            "a_sub",
            "L",
            "subumbrellar horizontal semi-axis (Table 4.1)",
        ),
        "shape.b_ex" => q("b_ex", "L", "exumbrellar vertical semi-axis (Table 4.1)"),
        "shape.b_sub" => q("b_sub", "L", "subumbrellar vertical semi-axis (Table 4.1)"),
        "shape.b_m" => q("b_m", "L", "vertical semi-axis of the margin (Table 4.1)"),
        "shape.d" => q("d", "L", "margin length below the centre (Table 4.1)"),
        "shape.edge_per_h" => q("", "h", "element edge along the surfaces"),
        "shape.layers" => q(
            "",
            "1",
            "element layers through the thickness (0: automatic)",
        ),
        "shape.mirrored" => q(
            "",
            "",
            "mesh one quadrant and reflect it (exact mirror symmetry)",
        ),
        _ => return None,
    })
}

/// A metric by name (`cycle3.mean_speed`, `window.cot`, `vibration.period`) of `scene`.
pub fn metric(scene: &str, name: &str) -> Option<Quantity> {
    let two_d = scene == "ch3";
    let leaf = name.rsplit_once('.').map_or(name, |(_, l)| l);
    let energy = if two_d { "rho L^4/s^2" } else { "rho L^5/s^2" };
    Some(match leaf {
        "mean_speed" => q("U", "L/s", "mean forward speed"),
        "distance" => q("D", "L", "forward distance over the cycle"),
        "distance_per_pulse" => q("D", "L", "mean forward distance per pulse"),
        "amplitude" => q("D_s", "L", "peak-to-peak amplitude of the bell diameter"),
        "diameter_min" | "diameter_max" => {
            q("", "L", "smallest / largest bell diameter in the cycle")
        }
        "power" => q(
            "P_in",
            if two_d { "rho L^4/s^3" } else { "rho L^5/s^3" },
            "mean input power of the driving force (eq. 3.3.3)",
        ),
        "cot" if two_d => q(
            "COT",
            "rho L^3/s^3",
            "cost of transport, P_in over D (eq. 3.3.4)",
        ),
        "cot" => q(
            "COT",
            "rho L^4/s^2",
            "cost of transport, the cycle's work per distance (eq. 5.2.2)",
        ),
        "strouhal" => q("St", "1", "Strouhal number f D / U (eq. 3.3.2, 5.2.4)"),
        "inverse_strouhal" => q("1/St", "1", "inverse Strouhal number U / (f D)"),
        "t_end" => q("t", "s", "time at the cycle's end"),
        "contraction" => q("", "1", "largest radial contraction 1 - R_min/R_start"),
        "radial_excursion" => q(
            "D_max^rad",
            "L",
            "largest radial displacement of the margin (eq. 5.2.4)",
        ),
        "work" => q(
            "W",
            energy,
            "work of the active tension over the cycle (eq. 5.2.3)",
        ),
        "tilt_change_deg" => q("", "deg", "change of the axis tilt over the cycle"),
        "offset_change_deg" => q(
            "",
            "deg",
            "change of the margin offset angle over the cycle",
        ),
        "tilt_end_deg" => q("", "deg", "axis tilt at the cycle's end"),
        "offset_end_deg" => q(
            "",
            "deg",
            "angular displacement at the cycle's end (Fig. 6.3)",
        ),
        "turn_rate_deg" => q("", "deg/cycle", "turn per cycle from the offset angle"),
        "turn_rate_mean_deg" => q(
            "",
            "deg/cycle",
            "turn per cycle from the cycle-mean offset angle",
        ),
        "tilt_rate_deg" | "tilt_rate_mean_deg" => q("", "deg/cycle", "axis tilt per cycle"),
        "max_volume_drift" => q("", "1", "largest |V/V_0 - 1| of the solid"),
        "natural_frequency" => q(
            "f_n",
            "1/s",
            "1 / the first full period of the free vibration",
        ),
        "half_period_frequency" => q("", "1/s", "1 / (2 x the time to the first turning point)"),
        "period" => q("", "s", "first full period of the free vibration"),
        "amplitude_ratio" => q("", "1", "second swing's amplitude over the first"),
        "first_cycle" | "last_cycle" => {
            q("", "cycle", "first / last cycle of the averaging window")
        }
        "time" => q("t", "s", "simulated time reached"),
        "dt_min" | "dt_max" => q("dt", "s", "smallest / largest step an adaptive run took"),
        "dt" => q(
            "dt",
            "s",
            "time step the run used (the last one, if adaptive)",
        ),
        _ if name.starts_with("conservation.") => q("", "1", "conservation check (relative)"),
        _ => return None,
    })
}

/// A cost measurement (`cost.*` columns).
pub fn cost(name: &str) -> Option<Quantity> {
    Some(match name {
        "steps" => q("", "1", "time steps taken"),
        "wall_seconds" => q("", "wall s", "wall-clock seconds of the stepping"),
        "ms_per_step" => q("", "wall ms", "wall-clock milliseconds per step"),
        "cpu_seconds" => q("", "CPU s", "CPU seconds of the accepted attempt"),
        "cpu_seconds_total" => q(
            "",
            "CPU s",
            "CPU seconds of the attempts since the job's last fresh start",
        ),
        "peak_rss_kb" => q("", "KiB", "peak resident memory of the accepted attempt"),
        _ => return None,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn symbols_and_units() {
        assert_eq!(
            parameter("ch3", "kb_scale").unwrap().symbol,
            "k_b / k_b,ref"
        );
        assert_eq!(parameter("ch4", "domain_y").unwrap().unit, "L");
        assert_eq!(metric("ch3", "window.mean_speed").unwrap().unit, "L/s");
        assert_eq!(metric("ch5", "cycle8.work").unwrap().unit, "rho L^5/s^2");
        assert_eq!(metric("ch3", "cycle2.cot").unwrap().symbol, "COT");
        assert!(parameter("ch4", "nonsense").is_none());
    }
}
