//! A run stopped, checkpointed and resumed ends bit for bit where an uninterrupted run ends.

use solver::checkpoint::{load, save, CheckpointError};
use solver::integrator::{Coupling, ImplicitSettings, Simulation, StepParams};
use solver::structure::fibre::{CurveSpec, FiberModel, PairForce, Waveform};
use solver::verify::ellipse_markers;
use solver::{FluidParams, Grid};

fn new_sim() -> Simulation<FiberModel, 2> {
    let grid = Grid::new_2d(32, 48, 1.0, 1.5).unwrap();
    let (x0, dq) = ellipse_markers(120, 0.3, 0.2);
    let x0: Vec<[f64; 2]> = x0.iter().map(|p| [p[0], p[1] + 0.25]).collect();
    let mut b = FiberModel::builder();
    b.curve(&x0, 0, &CurveSpec::closed(1.0, 1e-4, dq), |l| 0.95 * l);
    // A time-dependent external force, so that resuming at the wrong time would show.
    b.external(Box::new(PairForce {
        pairs: vec![(5, 55, dq), (10, 50, dq)],
        waveform: Waveform::Sine {
            amplitude: 2.0,
            frequency: 3.0,
            phase: 0.0,
        },
    }));
    let model = b.build(x0.len());
    let fluid = FluidParams::new(1.0, 0.02);
    let mut sim = Simulation::new(&grid, fluid, model, x0, StepParams::new(0.0));
    let dt = 0.5 * sim.estimate_dt(1.0, 0.5).limit();
    sim.set_dt(dt);
    sim
}

fn bits(sim: &Simulation<FiberModel, 2>) -> Vec<u64> {
    sim.positions()
        .iter()
        .flatten()
        .chain(sim.node_velocities().iter().flatten())
        .chain(sim.fluid().velocity().iter().flatten())
        .map(|v| v.to_bits())
        .chain([sim.time().to_bits(), sim.steps()])
        .collect()
}

#[test]
fn resumed_run_is_bit_identical() {
    let dir = std::env::temp_dir().join(format!("jb-ckpt-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("state.ckpt");

    let mut straight = new_sim();
    straight.run(60, &mut []).unwrap();

    let mut first = new_sim();
    first.run(25, &mut []).unwrap();
    save(&first, &path, "cfg-1").unwrap();
    drop(first);
    let mut resumed = new_sim();
    load(&mut resumed, &path, "cfg-1").unwrap();
    assert_eq!(resumed.steps(), 25);
    resumed.run(35, &mut []).unwrap();

    assert!(
        straight.fluid().max_speed()[0] > 1e-3,
        "the flow must be non-trivial"
    );
    assert_eq!(bits(&straight), bits(&resumed));
    std::fs::remove_dir_all(&dir).unwrap();
}

/// The same run with the implicit coupling at 8x the explicit rule's step.
fn new_implicit_sim() -> Simulation<FiberModel, 2> {
    let mut sim = new_sim();
    let dt = 8.0 * sim.params().dt;
    sim.set_dt(dt);
    sim.set_coupling(Coupling::Implicit, ImplicitSettings::default())
        .unwrap();
    sim
}

#[test]
fn resumed_implicit_run_is_bit_identical() {
    let dir = std::env::temp_dir().join(format!("jb-ckpt-imp-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("state.ckpt");

    let mut straight = new_implicit_sim();
    straight.run(30, &mut []).unwrap();

    let mut first = new_implicit_sim();
    first.run(13, &mut []).unwrap();
    save(&first, &path, "cfg-imp").unwrap();
    drop(first);
    let mut resumed = new_implicit_sim();
    load(&mut resumed, &path, "cfg-imp").unwrap();
    resumed.run(17, &mut []).unwrap();

    let stats = straight.implicit_stats().unwrap();
    assert_eq!(stats.steps, 30);
    assert!(stats.krylov > 0, "the implicit solve must have worked");
    assert!(straight.fluid().max_speed()[0] > 1e-3);
    assert_eq!(bits(&straight), bits(&resumed));
    std::fs::remove_dir_all(&dir).unwrap();
}

/// Rewrites a checkpoint in the layout from before node velocities were stored: no
/// `velocities` in the header, one array fewer, a fresh checksum.
fn without_velocities(bytes: &[u8]) -> Vec<u8> {
    use sha2::{Digest, Sha256};
    let body = &bytes[..bytes.len() - 32];
    let u64_at = |p: usize| u64::from_le_bytes(body[p..p + 8].try_into().unwrap()) as usize;
    let hlen = u64_at(8);
    let mut header: serde_json::Value = serde_json::from_slice(&body[16..16 + hlen]).unwrap();
    assert_eq!(header["velocities"], true);
    header.as_object_mut().unwrap().remove("velocities");
    let h = serde_json::to_vec(&header).unwrap();
    let mut p = 16 + hlen;
    let count = u64_at(p);
    p += 8;
    let first_array = p;
    for _ in 0..count - 1 {
        p += 8 + 8 * u64_at(p);
    }
    let mut out = body[..8].to_vec();
    out.extend_from_slice(&(h.len() as u64).to_le_bytes());
    out.extend_from_slice(&h);
    out.extend_from_slice(&((count - 1) as u64).to_le_bytes());
    out.extend_from_slice(&body[first_array..p]);
    let sum = Sha256::digest(&out);
    out.extend_from_slice(&sum);
    out
}

#[test]
fn a_checkpoint_from_before_node_velocities_still_resumes_an_explicit_run() {
    let dir = std::env::temp_dir().join(format!("jb-ckpt-old-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("state.ckpt");
    let mut straight = new_sim();
    straight.run(40, &mut []).unwrap();
    let mut first = new_sim();
    first.run(15, &mut []).unwrap();
    save(&first, &path, "cfg-old").unwrap();
    let old = without_velocities(&std::fs::read(&path).unwrap());
    std::fs::write(&path, old).unwrap();
    let mut resumed = new_sim();
    load(&mut resumed, &path, "cfg-old").unwrap();
    resumed.run(25, &mut []).unwrap();
    assert_eq!(bits(&straight), bits(&resumed));
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn damaged_or_foreign_checkpoints_are_refused() {
    let dir = std::env::temp_dir().join(format!("jb-ckpt-bad-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("state.ckpt");
    let mut sim = new_sim();
    sim.run(3, &mut []).unwrap();
    save(&sim, &path, "cfg-a").unwrap();
    let left: Vec<_> = std::fs::read_dir(&dir)
        .unwrap()
        .map(|e| e.unwrap().file_name())
        .filter(|n| n != "state.ckpt")
        .collect();
    assert!(left.is_empty(), "temporary files left behind: {left:?}");

    let mut other = new_sim();
    assert!(matches!(
        load(&mut other, &path, "cfg-b"),
        Err(CheckpointError::Mismatch(_))
    ));
    let mut bytes = std::fs::read(&path).unwrap();
    let mid = bytes.len() / 2;
    bytes[mid] ^= 0x40;
    std::fs::write(&path, &bytes).unwrap();
    assert!(matches!(
        load(&mut other, &path, "cfg-a"),
        Err(CheckpointError::Corrupt(_))
    ));
    std::fs::write(&path, &bytes[..100]).unwrap();
    assert!(matches!(
        load(&mut other, &path, "cfg-a"),
        Err(CheckpointError::Corrupt(_))
    ));
    // A refused checkpoint leaves the simulation untouched.
    assert_eq!(other.steps(), 0);
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn observers_sample_on_their_interval() {
    use solver::observe::{Recorder, Snapshots};
    let mut sim = new_sim();
    let mut rec = Recorder::new(5)
        .column("kinetic", |s: &Simulation<FiberModel, 2>| {
            s.fluid().kinetic_energy()
        })
        .column("momentum_x", |s| s.fluid().momentum()[0]);
    let mut snaps = Snapshots::new(10);
    sim.run(20, &mut [&mut rec, &mut snaps]).unwrap();
    assert_eq!(rec.header(), vec!["t", "step", "kinetic", "momentum_x"]);
    assert_eq!(
        rec.series("step").unwrap(),
        vec![0.0, 5.0, 10.0, 15.0, 20.0]
    );
    assert_eq!(snaps.positions.len(), 3);
    assert_eq!(snaps.positions[2], sim.positions());
    // Energy enters through the external force, so the kinetic energy grows from zero.
    let ke = rec.series("kinetic").unwrap();
    assert_eq!(ke[0], 0.0);
    assert!(ke[4] > 0.0);
}
