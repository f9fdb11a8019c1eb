//! The ch. 4 oblate bell on a coarse 3D grid (h = L/16, 2L × 2L × 2.5L box): it contracts
//! and recovers each cycle, swims, keeps its volume and never inverts an element.

use solver::scenes::oblate_bell::{OblateBell, OblateBellRun};

#[test]
fn reference_bell_contracts_recovers_and_swims_with_its_volume_kept() {
    let p = OblateBell {
        cells_per_length: 16,
        domain: [2.0, 2.0, 2.5],
        center: [1.0, 1.0, 1.0],
        ..Default::default()
    };
    let mut run = OblateBellRun::new(&p).unwrap();
    let r = run.run_cycles(2);
    assert!(r.diverged.is_none(), "{:?}", r.diverged);
    assert_eq!(r.cycles.len(), 2);
    for c in &r.cycles {
        // A visible contraction (the seed's Aurelia-like bell: tens of percent)…
        assert!(c.contraction > 0.2, "{c:?}");
        // …and a recovery by the end of the cycle.
        assert!(c.radius[2] > 0.9 * c.radius[0], "{c:?}");
    }
    let advance = r.cycles[1].apex[1] - r.cycles[0].apex[0];
    assert!(advance > 0.05, "apex moved {advance}");
    assert!(
        r.max_volume_drift < 0.01,
        "volume drift {}",
        r.max_volume_drift
    );
}
