//! The far field: a following box against the lab box, and the fringe's wake figures.

use super::{run, Mode, ProlateBell, RunOutcome};
use crate::fluid::fringe::Fringe;
use crate::scenes::Frame;

#[test]
fn a_following_box_swims_like_the_lab_box_its_fringe_reports_the_wake_and_one_that_does_not_fit_is_refused(
) {
    let p = ProlateBell {
        cells_per_length: 16,
        domain: [3.0, 4.0],
        ..ProlateBell::default()
    };
    let report = |p: &ProlateBell| {
        let mut r = run(p, Mode::Driven, 2.0).unwrap();
        r.wall_seconds = 0.0;
        r.ms_per_step = 0.0;
        r
    };
    let lab = report(&p);
    let follow = report(&ProlateBell {
        frame: Frame::Follow,
        ..p.clone()
    });
    assert!(
        matches!(lab.outcome, RunOutcome::Completed),
        "{:?}",
        lab.outcome
    );
    assert_eq!(lab.cycles.len(), follow.cycles.len());
    // Relabelled, not re-solved: the same swimming to round-off, in the lab frame.
    for (a, b) in lab.cycles.iter().zip(&follow.cycles) {
        let (a, b) = (
            serde_json::to_value(a).unwrap(),
            serde_json::to_value(b).unwrap(),
        );
        for key in ["mean_speed", "amplitude"] {
            let (x, y) = (a[key].as_f64().unwrap(), b[key].as_f64().unwrap());
            assert!(
                (x - y).abs() <= 1e-9 * x.abs().max(1e-3),
                "{key}: {x} vs {y}"
            );
        }
    }
    assert!(
        lab.cycles[1].mean_speed > 0.05,
        "the bell swims a few cells"
    );
    assert!(lab.cycles.iter().all(|c| c.fringe_momentum.is_none()));

    // A slab of strength 0 changes no bit; one of strength 10 reports, per cycle, the
    // wake's downward momentum it brought to rest and the energy it took.
    let slab = |strength| Fringe {
        start: 3.25,
        thickness: 0.75,
        strength,
        ramp: None,
    };
    let idle = report(&ProlateBell {
        frame: Frame::Follow,
        fringe: Some(slab(0.0)),
        ..p.clone()
    });
    for (a, b) in follow.cycles.iter().zip(&idle.cycles) {
        assert_eq!(a.mean_speed.to_bits(), b.mean_speed.to_bits());
        assert_eq!(b.fringe_momentum, Some(0.0));
    }
    let damped = report(&ProlateBell {
        frame: Frame::Follow,
        fringe: Some(slab(10.0)),
        ..p.clone()
    });
    for c in &damped.cycles {
        let (m, e) = (c.fringe_momentum.unwrap(), c.fringe_energy.unwrap());
        assert!(m <= 0.0 && e >= 0.0, "cycle {}: {m} {e}", c.cycle);
    }
    assert!(
        damped.cycles[1].fringe_momentum.unwrap() < 0.0,
        "by the second cycle the wake reaches the slab"
    );
    let bad = ProlateBell {
        fringe: Some(Fringe {
            start: 3.0,
            thickness: 2.5,
            strength: 5.0,
            ramp: None,
        }),
        ..p.clone()
    };
    assert_eq!(bad.validate().unwrap_err().0, "fringe.thickness");
}
