//! The seed's trends, measured on the quick profiles of the shipped study files: each test
//! expands a sub-study of `studies/chN.toml --profile quick` exactly as `jellybatch submit`
//! would, runs its jobs with `jellybatch run --jobs 2` and checks the trend the chapter
//! reports. These are the trends the quick grids are fine enough to show.

use orchestrator::db::Db;
use orchestrator::output::report::power_law_exponent;
use orchestrator::study::load_profile;
use std::path::PathBuf;

fn study_file(name: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("../studies")
        .join(name)
}

/// Runs the jobs of sub-study `sub` (two at once) and returns, per job, its swept value of
/// `key` and its metrics.
fn run_sub(file: &str, sub: &str, key: &str) -> Vec<(f64, Vec<(String, f64)>)> {
    run_some(file, sub, key, |_| true)
}

/// [`run_sub`] for the jobs whose value of `key` passes `keep`: they are submitted to a
/// database of their own and run by `jellybatch run --jobs 2`, the real scheduler with its
/// retry rule (a diverged job is retried at half the step as often as the study's
/// `retry_diverged` allows; one that still diverges keeps no metrics).
fn run_some(
    file: &str,
    sub: &str,
    key: &str,
    keep: impl Fn(f64) -> bool,
) -> Vec<(f64, Vec<(String, f64)>)> {
    let mut study = load_profile(&study_file(file), Some("quick")).expect("the study file parses");
    study
        .jobs
        .retain(|j| j.sub == sub && j.spec.params[key].as_f64().is_some_and(&keep));
    assert!(!study.jobs.is_empty(), "{file}: no sub-study {sub}");
    assert!(
        study.jobs.iter().all(|j| j.upstream.is_empty()),
        "{sub}: a trend sub-study runs on its own"
    );
    let dir = std::env::temp_dir().join(format!("jb-trends-{sub}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let db_path = dir.join("jb.db");
    Db::open(&db_path).unwrap().submit(&study).unwrap();
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_jellybatch"))
        .arg("--db")
        .arg(&db_path)
        .args(["run", "--jobs", "2", "--heartbeat", "1"])
        .output()
        .unwrap();
    // 3: some job diverged or failed (the trends below read the ones that succeeded).
    assert!(
        matches!(out.status.code(), Some(0 | 3)),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let rows = Db::open_read_only(&db_path)
        .unwrap()
        .jobs_of(&study.name)
        .unwrap();
    let _ = std::fs::remove_dir_all(&dir);
    let mut runs: Vec<(f64, Vec<(String, f64)>)> = rows
        .iter()
        .map(|j| {
            let at = j.spec.params[key].as_f64().unwrap();
            match j.state.as_str() {
                "succeeded" => {
                    let physics = j
                        .metrics
                        .iter()
                        .filter(|m| m.2 == "physics")
                        .map(|m| (m.0.clone(), m.1))
                        .collect();
                    (at, physics)
                }
                state => {
                    assert_eq!(state, "diverged", "{sub} {:?}: {:?}", j.labels, j.reason);
                    assert!(j.reason.as_deref().is_some_and(|r| r.contains("at t =")));
                    (at, Vec::new())
                }
            }
        })
        .collect();
    runs.sort_by(|a, b| a.0.total_cmp(&b.0));
    runs
}

fn get(metrics: &[(String, f64)], name: &str) -> Option<f64> {
    metrics.iter().find(|(n, _)| n == name).map(|m| m.1)
}

fn frequency_exponent(sub: &str) -> (f64, Vec<(f64, f64)>) {
    let runs = run_sub("ch3.toml", sub, "kb_scale");
    assert_eq!(runs.len(), 5);
    let pts: Vec<(f64, f64)> = runs
        .iter()
        .map(|(kb, m)| {
            (
                *kb,
                get(m, "vibration.natural_frequency").expect("a frequency"),
            )
        })
        .collect();
    (power_law_exponent(&pts).unwrap(), pts)
}

#[test]
fn ch3_quick_natural_frequency_rises_with_beam_stiffness() {
    // Seed Fig. 3.3 over k_b = 2^-2 … 2^2 k_b_ref. At the table's k_s the springs'
    // compliance flattens the seed's √k_b to about k_b^0.25 (docs/model-notes.md).
    let (e, pts) = frequency_exponent("fv");
    assert!(pts.windows(2).all(|w| w[1].1 > w[0].1), "{pts:?}");
    assert!((0.15..0.4).contains(&e), "exponent {e}: {pts:?}");
}

#[test]
fn ch3_quick_natural_frequency_goes_as_the_root_of_beam_stiffness_with_stiff_springs() {
    let (e, pts) = frequency_exponent("fv-stiff");
    assert!((0.4..0.6).contains(&e), "exponent {e}: {pts:?}");
}

#[test]
fn ch3_quick_natural_frequency_falls_as_viscosity_rises() {
    // Seed Fig. 3.12, μ = 2^-1 … 2^6 μ_ref: every measured frequency is below the one at the
    // next lower viscosity (a run too damped to swing back reports none).
    let runs = run_sub("ch3.toml", "visc-fv", "mu_scale");
    let f: Vec<(f64, f64)> = runs
        .iter()
        .filter_map(|(mu, m)| get(m, "vibration.natural_frequency").map(|f| (*mu, f)))
        .collect();
    assert!(f.len() >= 5, "too few frequencies: {f:?}");
    assert!(f.windows(2).all(|w| w[1].1 < w[0].1), "{f:?}");
}

/// `(swept value, metric)` of the last cycle of each run.
/// Runs that diverged even at the retry's step are left out (they have no metrics).
fn last_cycle(runs: &[(f64, Vec<(String, f64)>)], field: &str, cycle: u32) -> Vec<(f64, f64)> {
    runs.iter()
        .filter(|(_, m)| !m.is_empty())
        .map(|(x, m)| {
            let name = format!("cycle{cycle}.{field}");
            (
                *x,
                get(m, &name).unwrap_or_else(|| panic!("{name} missing at {x}")),
            )
        })
        .collect()
}

#[test]
fn ch4_quick_contraction_and_speed_rise_with_applied_tension() {
    // Seed §4.3.1 (Fig. 4.9): with η_base = 10, η_tot = 40, raising T_max from 2000 to
    // 10000 raises both the radial displacement and the forward speed. The quick
    // profile's adaptive step carries all five through (at the fixed step of the estimate
    // the T_max = 8000 bell diverged at both the estimate and half of it; a run that
    // diverges is a recorded outcome, left out).
    let runs = run_sub("ch4.toml", "tension", "t_max");
    assert_eq!(runs.len(), 5);
    let contraction = last_cycle(&runs, "contraction", 2);
    let speed = last_cycle(&runs, "mean_speed", 2);
    assert!(contraction.len() >= 4, "{contraction:?}");
    assert!(
        contraction.windows(2).all(|w| w[1].1 > w[0].1),
        "contraction {contraction:?}"
    );
    assert!(speed.windows(2).all(|w| w[1].1 > w[0].1), "speed {speed:?}");
}

#[test]
fn ch5_quick_speed_rises_and_cost_of_transport_falls_with_reynolds_number() {
    // Seed §5.3 (Figs. 5.1, 5.8): from Re = 5 to 500 the bell swims faster and spends
    // less work per distance. (At Re = 1 the quick bell contracts by only 7 %, so its work
    // and its distance are both near zero and their ratio says little; above Re = 500 the
    // L/16 grid no longer resolves the boundary layers and the speed falls again.)
    let runs = run_some("ch5.toml", "reynolds", "re", |re| {
        [5.0, 50.0, 500.0].contains(&re)
    });
    assert_eq!(runs.len(), 3);
    let speed = last_cycle(&runs, "mean_speed", 2);
    let cot = last_cycle(&runs, "cot", 2);
    assert!(speed.windows(2).all(|w| w[1].1 > w[0].1), "speed {speed:?}");
    assert!(cot.windows(2).all(|w| w[1].1 < w[0].1), "COT {cot:?}");
}

#[test]
fn every_shipped_study_file_expands_into_jobs() {
    // What `jellybatch submit` checks first: each file in `studies/` (and its quick
    // profile, where it has one) parses and expands, every sub-study into at least one
    // job, and no job twice within a sub-study.
    let dir = study_file("");
    let mut files: Vec<PathBuf> = std::fs::read_dir(&dir)
        .unwrap()
        .flatten()
        .map(|e| e.path())
        .filter(|p| p.extension().is_some_and(|e| e == "toml"))
        .collect();
    files.sort();
    assert!(files.len() >= 6, "{files:?}");
    for f in &files {
        let text = std::fs::read_to_string(f).unwrap();
        let profiles: &[Option<&str>] = if text.contains("[profile.quick]") {
            &[None, Some("quick")]
        } else {
            &[None]
        };
        for &p in profiles {
            let study = load_profile(f, p).unwrap_or_else(|e| panic!("{}: {e}", f.display()));
            assert!(!study.jobs.is_empty(), "{}", f.display());
            let mut seen = std::collections::HashSet::new();
            for j in &study.jobs {
                assert!(
                    seen.insert((j.sub.clone(), j.spec.key())),
                    "{} ({p:?}): a job twice in sub-study {}",
                    f.display(),
                    j.sub
                );
            }
        }
    }
}
