//! The mirror boxes against the whole box, and jobs that resume bit for bit whatever the
//! thread count: the tests that run one bell in several boxes or pieces.

use super::job::OblateJob;
use super::params::{OblateBell, Symmetry};
use super::report::OblateReport;
use super::run::OblateBellRun;
use super::sample::BellSample;
use crate::coupling::delta::Kernel;
use crate::fluid::fringe::Fringe;
use crate::scenes::oblate_bell::mesh::BellShape;
use crate::scenes::Frame;
use crate::structure::fe::dilatation::DilatationPatch;
use crate::structure::fe::quadratic::Element;

/// The coarse bell on the mirrored mesh at a pinned step, in the box `symmetry`.
fn mirrored_bell(symmetry: Symmetry, wave_travel: f64) -> OblateBell {
    OblateBell {
        cells_per_length: 12,
        domain: [2.0, 2.0, 2.5],
        center: [1.0, 1.0, 1.0],
        shape: BellShape {
            mirrored: true,
            ..Default::default()
        },
        dt: 0.01,
        wave_travel,
        symmetry,
        ..Default::default()
    }
}

fn samples(p: &OblateBell, steps: u64) -> Vec<BellSample> {
    let mut run = OblateBellRun::new(p).unwrap();
    let mut out = vec![run.sample()];
    run.run(steps, 5, &mut out).unwrap();
    out
}

#[test]
fn a_quarter_or_half_box_is_the_whole_box_to_round_off() {
    for (symmetry, wave) in [(Symmetry::Quarter, 0.0), (Symmetry::Half, 1.0)] {
        let whole = samples(&mirrored_bell(Symmetry::None, wave), 20);
        let part = samples(&mirrored_bell(symmetry, wave), 20);
        for (a, b) in whole.iter().zip(&part) {
            for (x, y) in [
                (a.margin_radius, b.margin_radius),
                (a.apex_z, b.apex_z),
                (a.volume_ratio, b.volume_ratio),
                (a.margin_tension, b.margin_tension),
            ] {
                assert!((x - y).abs() <= 1e-11 * x.abs(), "{symmetry:?}: {x} vs {y}");
            }
            // Angles in degrees: the whole box's are round-off about zero (quarter)
            // or the turn itself (half).
            for (x, y) in [(a.tilt_deg, b.tilt_deg), (a.offset_deg, b.offset_deg)] {
                assert!(
                    (x - y).abs() <= 1e-9 * (1.0 + x.abs()),
                    "{symmetry:?}: {x} vs {y}"
                );
            }
        }
        // The half box's turning bell does turn: the test compares something.
        if wave > 0.0 {
            assert!(
                whole.last().unwrap().tilt_deg.abs() > 1e-6,
                "{:?}",
                whole.last()
            );
        }
    }
}

/// A one-cycle quarter-box job at the adaptive step, run in a pool of `threads[0]`;
/// with `stop`, checkpointed after that many steps and resumed in a new job in a pool
/// of `threads[1]`.
fn quarter_job_report(threads: [usize; 2], stop: Option<u64>) -> String {
    quarter_job_report_of(Element::Linear, threads, stop)
}

/// [`quarter_job_report`] of a bell of `element`s.
fn quarter_job_report_of(element: Element, threads: [usize; 2], stop: Option<u64>) -> String {
    quarter_job_report_with(element, DilatationPatch::Cell, threads, stop)
}

/// [`quarter_job_report`] of a bell of `element`s whose dilatation spans `dilatation`.
fn quarter_job_report_with(
    element: Element,
    dilatation: DilatationPatch,
    threads: [usize; 2],
    stop: Option<u64>,
) -> String {
    let p = OblateBell {
        element,
        dilatation,
        dt: 0.0,
        adaptive_dt: true,
        dt_fraction: 0.8,
        ..mirrored_bell(Symmetry::Quarter, 0.0)
    };
    let tag = format!("{element:?}-{dilatation:?}");
    job_report_of(&p, threads, stop, &tag)
}

/// The report of job `p` run on `threads[0]` threads up to step `stop`, checkpointed,
/// resumed in a new job and finished on `threads[1]` (straight through if `stop` is
/// None), with the wall time zeroed.
fn job_report_of(p: &OblateBell, threads: [usize; 2], stop: Option<u64>, tag: &str) -> String {
    let p = p.clone();
    let element = p.element;
    let pool = |t: usize| {
        rayon::ThreadPoolBuilder::new()
            .num_threads(t)
            .build()
            .unwrap()
    };
    let mut job = pool(threads[0]).install(|| {
        let mut job = OblateJob::new(&p, 1).unwrap();
        if let Some(stop) = stop {
            assert!(!job.advance(stop), "the job ends after the checkpoint");
        }
        job
    });
    if stop.is_some() {
        let dir = std::env::temp_dir().join(format!(
            "jellybatch-quarter-resume-{}-{}-{}-{tag}",
            std::process::id(),
            threads[0],
            threads[1]
        ));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("checkpoint.bin");
        job.save_checkpoint(&path).unwrap();
        job = OblateJob::new(&p, 1).unwrap();
        job.resume(&path).unwrap();
        std::fs::remove_dir_all(&dir).unwrap();
    }
    pool(threads[1]).install(|| {
        while !job.advance(u64::MAX) {}
        let mut report = job.report();
        assert!(report.diverged.is_none(), "{:?}", report.diverged);
        let least = if element.is_linear() { 0.1 } else { 0.02 };
        assert!(report.cycles[0].contraction > least, "the bell contracts");
        report.wall_seconds = 0.0;
        serde_json::to_string(&report).unwrap()
    })
}

#[test]
fn a_quarter_box_job_resumes_and_ignores_the_thread_count() {
    let straight = quarter_job_report([1, 1], None);
    // Mid-segment, between two re-estimates of the step.
    assert_eq!(quarter_job_report([1, 1], Some(37)), straight, "resumed");
    assert_eq!(quarter_job_report([2, 2], None), straight, "two threads");
    assert_eq!(
        quarter_job_report([2, 1], Some(37)),
        straight,
        "checkpointed on two threads, resumed on one"
    );
    assert_eq!(
        quarter_job_report([1, 2], Some(37)),
        straight,
        "checkpointed on one thread, resumed on two"
    );
}

#[test]
fn a_quadratic_bell_resumes_ignores_the_thread_count_and_keeps_its_mirror_symmetry() {
    let straight = quarter_job_report_of(Element::Quadratic, [1, 1], None);
    assert_eq!(
        quarter_job_report_of(Element::Quadratic, [2, 1], Some(37)),
        straight,
        "checkpointed on two threads, resumed on one"
    );
    assert_eq!(
        quarter_job_report_of(Element::Quadratic, [1, 2], None),
        straight,
        "two threads"
    );
    // The quarter box is the whole box of the mirrored quadratic mesh to round-off:
    // the pieces of reflected elements are reflected.
    // Its stable step is shorter than the linear bell's 0.01.
    let bell = |symmetry| OblateBell {
        element: Element::Quadratic,
        dt: 0.004,
        ..mirrored_bell(symmetry, 0.0)
    };
    let whole = quarter_is_whole(bell);
    assert!(whole.last().unwrap().margin_radius < whole[0].margin_radius);
}

/// Asserts that 20 steps of `bell(Quarter)` are those of `bell(None)` to round-off;
/// returns the whole box's samples.
fn quarter_is_whole(bell: impl Fn(Symmetry) -> OblateBell) -> Vec<BellSample> {
    let whole = samples(&bell(Symmetry::None), 20);
    let part = samples(&bell(Symmetry::Quarter), 20);
    for (a, b) in whole.iter().zip(&part) {
        for (x, y) in [
            (a.margin_radius, b.margin_radius),
            (a.apex_z, b.apex_z),
            (a.volume_ratio, b.volume_ratio),
        ] {
            assert!((x - y).abs() <= 1e-11 * x.abs(), "{x} vs {y}");
        }
    }
    whole
}

#[test]
fn a_bell_with_column_dilatations_resumes_ignores_threads_and_keeps_its_mirror_symmetry() {
    let col = DilatationPatch::Column;
    let straight = quarter_job_report_with(Element::Linear, col, [1, 1], None);
    assert_ne!(
        straight,
        quarter_job_report([1, 1], None),
        "the patches change the bell"
    );
    assert_eq!(
        quarter_job_report_with(Element::Linear, col, [2, 1], Some(37)),
        straight,
        "checkpointed on two threads, resumed on one"
    );
    assert_eq!(
        quarter_job_report_with(Element::Linear, col, [1, 2], None),
        straight,
        "two threads"
    );
    // A column of the mirrored mesh never crosses a mirror plane: the quarter box is
    // the whole box to round-off.
    let bell = |symmetry| OblateBell {
        dilatation: col,
        ..mirrored_bell(symmetry, 0.0)
    };
    quarter_is_whole(bell);
}

#[test]
fn the_divergence_free_kernel_the_stabilisers_and_the_fringe_keep_the_quarter_box_the_whole_box() {
    // The folds at the mirror planes are kernel-blind: the composite B-spline bell in
    // the quarter box is still the whole box's to round-off.
    let bell = |symmetry| OblateBell {
        kernel: Kernel::CompositeBspline,
        thickness_modulus: 50.0,
        barrier_modulus: 50.0,
        fringe: Some(Fringe {
            start: 1.9,
            thickness: 0.5,
            strength: 10.0,
            ramp: None,
        }),
        dt: 0.004,
        ..mirrored_bell(symmetry, 0.0)
    };
    let with = quarter_is_whole(bell);
    let without = quarter_is_whole(|symmetry| OblateBell {
        dt: 0.004,
        ..mirrored_bell(symmetry, 0.0)
    });
    assert_ne!(with.last(), without.last(), "the kernel changes the bell");
}

#[test]
fn a_following_box_with_a_fringe_resumes_bit_for_bit_and_reports_in_the_lab() {
    // h = L/24: the bell's centroid drifts whole cells within the cycle.
    let bell = |frame| OblateBell {
        cells_per_length: 24,
        domain: [2.0, 2.0, 2.5],
        dt: 0.0,
        adaptive_dt: true,
        dt_fraction: 0.8,
        frame,
        fringe: Some(Fringe {
            start: 2.0,
            thickness: 0.5,
            strength: 10.0,
            ramp: None,
        }),
        ..mirrored_bell(Symmetry::Quarter, 0.0)
    };
    let follow = bell(Frame::Follow);
    let straight = job_report_of(&follow, [1, 1], None, "follow");
    assert_eq!(
        job_report_of(&follow, [2, 1], Some(41), "follow"),
        straight,
        "checkpointed on two threads mid-run, resumed on one"
    );
    let report: OblateReport = serde_json::from_str(&straight).unwrap();
    let shift = report
        .box_shift
        .expect("a following frame reports its shift");
    assert_eq!(shift[..2], [0, 0], "a quarter box moves along z only");
    assert!(shift[2] >= 1, "the box followed the bell: {shift:?}");
    // The apex rises in the lab, not in the box: its lab height is what the box
    // started with plus the shift.
    let lab: OblateReport =
        serde_json::from_str(&job_report_of(&bell(Frame::Lab), [1, 1], None, "lab")).unwrap();
    let (rise_follow, rise_lab) = (
        report.cycles[0].apex[1] - report.cycles[0].apex[0],
        lab.cycles[0].apex[1] - lab.cycles[0].apex[0],
    );
    assert!(rise_follow > 0.0);
    // The fringe stays 1 L ahead of the following bell but closes in on the lab one;
    // in one cycle they swim alike.
    assert!(
        (rise_follow / rise_lab - 1.0).abs() < 0.05,
        "{rise_follow} vs {rise_lab}"
    );
    let fringe = report.cycles[0]
        .fringe_momentum
        .expect("the fringe reports");
    assert!(fringe < 0.0, "the fringe stops the downward jet: {fringe}");
}

#[test]
fn a_box_that_would_break_the_scene_symmetry_is_refused() {
    let turning_quarter = mirrored_bell(Symmetry::Quarter, 1.0)
        .validate()
        .unwrap_err();
    assert_eq!(turning_quarter.0, "symmetry");
    assert!(turning_quarter.1.contains("half"), "{}", turning_quarter.1);
    let off_face = OblateBell {
        center: [1.01, 1.0, 1.0],
        ..mirrored_bell(Symmetry::Quarter, 0.0)
    };
    assert_eq!(off_face.validate().unwrap_err().0, "center");
    let odd_half = OblateBell {
        domain: [2.0, 2.0 + 1.0 / 6.0, 2.5],
        ..mirrored_bell(Symmetry::Half, 0.0)
    };
    assert_eq!(odd_half.validate().unwrap_err().0, "domain");
    // The key is left out of the whole box's JSON, so old jobs keep their identity.
    let json = serde_json::to_value(OblateBell::default()).unwrap();
    assert!(json.get("symmetry").is_none());
    let json = serde_json::to_value(mirrored_bell(Symmetry::Half, 0.0)).unwrap();
    assert_eq!(json["symmetry"], "half");
}

#[test]
fn a_quarter_box_plots_the_whole_plane_of_the_whole_box() {
    let run = |symmetry| {
        let mut r = OblateBellRun::new(&mirrored_bell(symmetry, 0.0)).unwrap();
        r.run(15, 15, &mut Vec::new()).unwrap();
        r.field_slice()
    };
    let (whole, quarter) = (run(Symmetry::None), run(Symmetry::Quarter));
    assert_eq!(quarter.na, whole.na - 1);
    assert_eq!(whole.label, quarter.label);
    // The quarter's lattice is the whole box's from its second column on.
    assert!((quarter.extent[0] - (whole.extent[0] + 1.0 / 12.0)).abs() < 1e-12);
    let scale = whole.values.iter().fold(0.0f32, |a, b| a.max(b.abs()));
    assert!(scale > 0.0);
    for k in 0..whole.nb {
        for i in 0..quarter.na {
            let (a, b) = (
                whole.values[i + 1 + whole.na * k],
                quarter.values[i + quarter.na * k],
            );
            assert!((a - b).abs() <= 1e-5 * scale, "({i}, {k}): {a} vs {b}");
        }
    }
    assert_eq!(quarter.outline.len(), whole.outline.len());
}
