//! The ch. 3 prolate bell on a coarse grid (h = L/32): the seed's trends, and physics that
//! must hold for any parameters.

use solver::scenes::prolate_bell::{run, BellReport, Mode, ProlateBell, RunOutcome, TableReading};

/// The coarse test scene: h = L/32, a 3L × 3L box for free vibration.
fn coarse() -> ProlateBell {
    ProlateBell {
        cells_per_length: 32,
        domain: [3.0, 3.0],
        center: [0.5, 0.45],
        ..Default::default()
    }
}

/// The driven test scene: the same grid in a 3L × 5L box (room to swim 10 cycles).
fn coarse_driven() -> ProlateBell {
    ProlateBell {
        domain: [3.0, 5.0],
        center: [0.5, 0.4],
        ..coarse()
    }
}

fn completed(r: &BellReport) {
    assert_eq!(
        r.outcome,
        RunOutcome::Completed,
        "run stopped: {:?}",
        r.outcome
    );
}

fn natural_frequency(p: &ProlateBell) -> f64 {
    let r = run(p, Mode::FreeVibration, 3.0).unwrap();
    completed(&r);
    r.vibration
        .as_ref()
        .and_then(|v| v.natural_frequency)
        .unwrap_or_else(|| panic!("no full period: {:?}", r.vibration))
}

#[test]
fn reference_free_vibration_is_near_the_seeds_frequency_only_per_marker() {
    let f = natural_frequency(&coarse());
    // Seed: 0.86 (AMR, h = L/64 at the finest level). See docs/model-notes.md for ours.
    assert!((0.65..1.0).contains(&f), "natural frequency {f}");
    // The literal per-length reading of Table 3.1 is ~128× softer: ~11× slower.
    let soft = ProlateBell {
        table_reading: TableReading::PerLength,
        ..coarse()
    };
    let r = run(&soft, Mode::FreeVibration, 14.0).unwrap();
    completed(&r);
    let fs = r.vibration.unwrap().half_period_frequency.unwrap();
    assert!(fs < 0.15 * f, "per-length reading {fs} vs per-marker {f}");
}

fn slope(xs: &[f64], ys: &[f64]) -> f64 {
    let n = xs.len() as f64;
    let (mx, my) = (xs.iter().sum::<f64>() / n, ys.iter().sum::<f64>() / n);
    xs.iter()
        .zip(ys)
        .map(|(x, y)| (x - mx) * (y - my))
        .sum::<f64>()
        / xs.iter().map(|x| (x - mx).powi(2)).sum::<f64>()
}

#[test]
fn natural_frequency_rises_with_bending_stiffness_and_scales_as_its_root_with_the_springs() {
    // The seed's sweep: k_b = 2^n k_b_ref, n = −2…2, at the table's k_s.
    let (mut xs, mut ys) = (Vec::new(), Vec::new());
    for n in -2..=2 {
        let p = ProlateBell {
            kb_scale: 2f64.powi(n),
            ..coarse()
        };
        xs.push(n as f64 * 2f64.ln());
        ys.push(natural_frequency(&p).ln());
    }
    assert!(ys.windows(2).all(|w| w[1] > w[0]), "not monotone: {ys:?}");
    // At the table's k_s = 20 k_b / L² the stretching compliance is in series with the
    // bending one and flattens the curve (docs/model-notes.md: exponent ≈ 0.25 here).
    let fixed_springs = slope(&xs, &ys);
    assert!(
        (0.15..0.6).contains(&fixed_springs),
        "exponent {fixed_springs}, ln f = {ys:?}"
    );
    // With the springs scaled alongside, the only change is the elastic time scale, and
    // the frequency follows √k_b (viscosity makes it inexact).
    let both = ProlateBell {
        kb_scale: 4.0,
        ks_scale: 4.0,
        ..coarse()
    };
    let exponent = (natural_frequency(&both).ln() - ys[2]) / 4f64.ln();
    assert!(
        (0.45..0.56).contains(&exponent),
        "k_b and k_s ×4: exponent {exponent}"
    );
}

#[test]
fn natural_frequency_falls_as_viscosity_rises() {
    let mut last = f64::INFINITY;
    for n in [0, 2, 4, 6] {
        let p = ProlateBell {
            mu_scale: 2f64.powi(n),
            ..coarse()
        };
        let r = run(&p, Mode::FreeVibration, 3.0).unwrap();
        completed(&r);
        // A heavily damped bell may never swing back, so compare the time to the first
        // turning point, which every run has.
        let f = r.vibration.unwrap().half_period_frequency.unwrap();
        assert!(
            f < last,
            "mu = 2^{n} mu_ref: frequency {f} not below {last}"
        );
        last = f;
    }
}

#[test]
fn driven_bell_swims_forward_and_high_viscosity_stops_it() {
    let reference = run(&coarse_driven(), Mode::Driven, 10.0).unwrap();
    completed(&reference);
    assert_eq!(reference.cycles.len(), 10);
    let w = reference.window.as_ref().unwrap();
    assert_eq!(w.cycles, [6, 10]);
    assert!(w.mean_speed > 0.05, "reference speed {}", w.mean_speed);
    assert!(w.cot.unwrap() > 0.0 && w.power > 0.0);
    // The drive force and every element act in equal and opposite pairs, and the fibre
    // is massless: the fluid's momentum must stay at round-off.
    assert!(reference.conservation.max_net_force < 1e-12);
    assert!(reference.conservation.max_momentum < 1e-10);

    let viscous = ProlateBell {
        mu_scale: 64.0,
        ..coarse_driven()
    };
    let slow = run(&viscous, Mode::Driven, 10.0).unwrap();
    completed(&slow);
    let ws = slow.window.unwrap().mean_speed;
    assert!(
        ws.abs() < 0.1 * w.mean_speed,
        "mu = 64 mu_ref speed {ws} vs reference {}",
        w.mean_speed
    );
}

#[test]
fn seed_parameter_extremes_run_at_the_default_step() {
    // The corners of the seed's ranges: f = 0.25…2, force 1/6…5/3 F_ref, mu up to 64.
    let cases = [
        (2.0, 5.0 / 3.0, 1.0, 3.0),
        (0.25, 5.0 / 3.0, 1.0, 1.0),
        (0.86, 5.0 / 3.0, 0.5, 3.0),
        (2.0, 1.0 / 6.0, 64.0, 2.0),
    ];
    for (f, force, mu, cycles) in cases {
        let p = ProlateBell {
            f,
            force_scale: force,
            mu_scale: mu,
            ..coarse_driven()
        };
        let r = run(&p, Mode::Driven, cycles).unwrap();
        completed(&r);
        assert_eq!(r.cycles.len(), cycles as usize);
        assert!(r
            .cycles
            .iter()
            .all(|c| c.amplitude.is_finite() && c.amplitude < 1.0));
    }
}

fn resumes_bit_for_bit(p: &ProlateBell, label: &str) {
    use solver::scenes::prolate_bell::BellRun;
    let mut straight = BellRun::new(p, Mode::Driven, 2.0).unwrap();
    straight.run_to_end();
    let dir = std::env::temp_dir().join(format!("jb-bell-ckpt-{label}-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("bell.ckpt");
    let mut first = BellRun::new(p, Mode::Driven, 2.0).unwrap();
    let half = first.derived().steps_per_cycle + 17;
    first.advance(half);
    first.save_checkpoint(&path).unwrap();
    drop(first);
    let mut resumed = BellRun::new(p, Mode::Driven, 2.0).unwrap();
    resumed.resume(&path).unwrap();
    assert_eq!(resumed.sim.steps(), half);
    resumed.run_to_end();
    let (a, b) = (straight.report(), resumed.report());
    assert_eq!(a.cycles, b.cycles);
    assert_eq!(a.conservation, b.conservation);
    assert_eq!(a.implicit, b.implicit, "{label}: solver work counts");
    assert_eq!(straight.probe.series, resumed.probe.series);
    assert_eq!(straight.sim.positions(), resumed.sim.positions());
    // Another run's checkpoint is refused.
    let other = ProlateBell {
        f: 0.5,
        ..p.clone()
    };
    let mut wrong = BellRun::new(&other, Mode::Driven, 2.0).unwrap();
    assert!(wrong.resume(&path).is_err());
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn a_checkpointed_driven_run_resumes_bit_for_bit() {
    let p = ProlateBell {
        cells_per_length: 16,
        domain: [2.0, 2.5],
        samples_per_cycle: 50,
        ..Default::default()
    };
    resumes_bit_for_bit(&p, "explicit");
    let implicit = ProlateBell {
        coupling: solver::integrator::Coupling::Implicit,
        ..p
    };
    resumes_bit_for_bit(&implicit, "implicit");
}

#[test]
fn with_inextensible_springs_natural_frequency_follows_the_square_root_of_k_b() {
    // The seed's §3.3.1 text: the springs only hold the length, the bending drives the
    // vibration. At 64× the table's k_s the bell no longer stretches, and the k_b sweep at
    // fixed k_s gives the seed's √k_b (measured: 0.498 here, 0.51 at 256×; model notes).
    let inextensible = |kb_scale: f64| ProlateBell {
        kb_scale,
        ks_scale: 64.0,
        ..coarse()
    };
    let lo = natural_frequency(&inextensible(0.25));
    let hi = natural_frequency(&inextensible(4.0));
    let exponent = (hi / lo).ln() / 16f64.ln();
    assert!(
        (0.4..0.6).contains(&exponent),
        "exponent {exponent}: f = {lo} at k_b/4, {hi} at 4 k_b"
    );
}
