//! `cargo bench -p orchestrator --bench study_scale`: `plan`, `submit`, `status` and
//! `export --csv` of a generated ch. 3 study of 100 000 jobs (100 drive frequencies × 100
//! force magnitudes × 10 beam stiffnesses), against the same study at 1 000 jobs in the
//! same run: the ratio per job says whether a command scales linearly (1.0) or worse.
//! `JELLYBATCH_BENCH_JOBS=N` sets the large study's size (N = 1000 · k², k whole).

use std::path::Path;
use std::process::Command;
use std::time::Instant;

const BIN: &str = env!("CARGO_BIN_EXE_jellybatch");

fn study(side: usize) -> String {
    format!(
        r#"[study]
name = "scale"
scene = "ch3"
[base]
cells_per_length = 24
domain = [2, 2.5]
[[sub]]
name = "drive"
mode = "driven"
cycles = 3
[sub.sweep]
f = {{ start = 0.5, stop = 2.0, n = {side} }}
force_scale = {{ start = 0.5, stop = 1.0, n = {side} }}
kb_scale = {{ start = 0.5, stop = 2.0, n = 10 }}
"#
    )
}

/// Seconds of each command on a fresh database.
fn measure(dir: &Path, side: usize) -> [f64; 4] {
    let _ = std::fs::remove_dir_all(dir);
    std::fs::create_dir_all(dir).unwrap();
    let file = dir.join("scale.toml");
    std::fs::write(&file, study(side)).unwrap();
    let db = dir.join("jb.db");
    let file = file.to_str().unwrap();
    let mut out = [0.0; 4];
    for (i, args) in [
        vec!["plan", file],
        vec!["submit", file],
        vec!["status"],
        vec!["export", "--csv"],
    ]
    .iter()
    .enumerate()
    {
        let t = Instant::now();
        let o = Command::new(BIN)
            .arg("--db")
            .arg(&db)
            .args(args)
            .output()
            .unwrap();
        out[i] = t.elapsed().as_secs_f64();
        assert!(
            o.status.success(),
            "{args:?}: {}",
            String::from_utf8_lossy(&o.stderr)
        );
    }
    out
}

fn main() {
    let jobs: usize = std::env::var("JELLYBATCH_BENCH_JOBS")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(100_000);
    let side = ((jobs / 10) as f64).sqrt().round() as usize;
    let dir = std::env::temp_dir().join(format!("jb-bench-scale-{}", std::process::id()));
    let small = measure(&dir, 10);
    let large = measure(&dir, side);
    let _ = std::fs::remove_dir_all(&dir);
    let n_large = 10 * side * side;
    println!("study of {n_large} jobs against 1000 (seconds; per-job ratio, 1 = linear):");
    for (i, name) in ["plan", "submit", "status", "export --csv"]
        .iter()
        .enumerate()
    {
        let ratio = (large[i] / n_large as f64) / (small[i] / 1000.0);
        println!(
            "  {name:13} {:8.2} s   {:6.3} s at 1000   per job x{ratio:.2}",
            large[i], small[i]
        );
    }
}
