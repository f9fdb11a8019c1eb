//! Field snapshots a job saves while it runs (`fields/` in its run directory) and
//! `jellybatch plot-field JOB --time T`, which draws the one nearest to `T`.
//!
//! A snapshot file is one JSON header line (time, label, lattice size, extent, structure
//! outline) followed by the values as little-endian `f32`: a 192 × 320 ch. 3 vorticity field
//! is 245 kB, a 3D xz-slice a fraction of that. Each is written atomically when the run
//! reaches its time; a resumed run rewrites the later ones with the same numbers, and a
//! retry from scratch removes them all first (its steps are numbered for another dt).

use crate::chart::{render_field, FieldPlot};
use serde::{Deserialize, Serialize};
use solver::checkpoint::write_atomically;
use solver::observe::vorticity::FieldSlice;
use std::path::{Path, PathBuf};

#[derive(Serialize, Deserialize)]
struct Header {
    t: f64,
    label: String,
    na: usize,
    nb: usize,
    extent: [f64; 4],
    outline: Vec<Vec<[f64; 2]>>,
}

/// The directory of a run's snapshots.
pub fn dir_of(run_dir: &Path) -> PathBuf {
    run_dir.join("fields")
}

/// Writes the snapshot taken at step `step`.
pub fn write(run_dir: &Path, step: u64, s: &FieldSlice) -> std::io::Result<PathBuf> {
    let header = Header {
        t: s.t,
        label: s.label.clone(),
        na: s.na,
        nb: s.nb,
        extent: s.extent,
        outline: s.outline.clone(),
    };
    let mut bytes = serde_json::to_vec(&header).expect("header serialises");
    bytes.push(b'\n');
    bytes.reserve(4 * s.values.len());
    for v in &s.values {
        bytes.extend_from_slice(&v.to_le_bytes());
    }
    let path = dir_of(run_dir).join(format!("step{step:010}.bin"));
    write_atomically(&path, &bytes)?;
    Ok(path)
}

/// Reads a snapshot file.
pub fn read(path: &Path) -> Result<FieldSlice, String> {
    let bytes = std::fs::read(path).map_err(|e| format!("{}: {e}", path.display()))?;
    let nl = bytes
        .iter()
        .position(|&b| b == b'\n')
        .ok_or_else(|| format!("{}: no header line", path.display()))?;
    let h: Header = serde_json::from_slice(&bytes[..nl])
        .map_err(|e| format!("{}: header: {e}", path.display()))?;
    let data = &bytes[nl + 1..];
    if data.len() != 4 * h.na * h.nb {
        return Err(format!(
            "{}: {} bytes of values for a {} x {} lattice",
            path.display(),
            data.len(),
            h.na,
            h.nb
        ));
    }
    let values = data
        .chunks_exact(4)
        .map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]]))
        .collect();
    Ok(FieldSlice {
        t: h.t,
        label: h.label,
        na: h.na,
        nb: h.nb,
        extent: h.extent,
        values,
        outline: h.outline,
    })
}

/// The snapshots of a run as `(time, path)`, in time order.
pub fn list(run_dir: &Path) -> Vec<(f64, PathBuf)> {
    let Ok(entries) = std::fs::read_dir(dir_of(run_dir)) else {
        return Vec::new();
    };
    let mut out: Vec<(f64, PathBuf)> = entries
        .flatten()
        .map(|e| e.path())
        .filter(|p| p.extension().is_some_and(|x| x == "bin"))
        .filter_map(|p| {
            // Only the header is needed for the time.
            let f = std::fs::File::open(&p).ok()?;
            let mut line = String::new();
            std::io::BufRead::read_line(&mut std::io::BufReader::new(f), &mut line).ok()?;
            let h: Header = serde_json::from_str(line.trim_end()).ok()?;
            Some((h.t, p))
        })
        .collect();
    out.sort_by(|a, b| a.0.total_cmp(&b.0));
    out
}

/// Draws the snapshot of `run_dir` nearest to each time in `times` into `out`, titled with
/// `about` (the job's study, sub-study and parameters); returns the PNG paths (an SVG is
/// written beside each).
pub fn plot(
    run_dir: &Path,
    name: &str,
    about: &str,
    times: &[f64],
    out: &Path,
) -> Result<Vec<PathBuf>, String> {
    let all = list(run_dir);
    if !run_dir.is_dir() {
        return Err(format!(
            "{}: the job's run directory is gone (deleted or moved); `jellybatch retry` runs the job again",
            run_dir.display()
        ));
    }
    if all.is_empty() {
        return Err(format!(
            "{}: the job saved no field snapshots (jobs run before snapshots existed have none)",
            dir_of(run_dir).display()
        ));
    }
    let mut files = Vec::new();
    for &t in times {
        let (ts, path) = all
            .iter()
            .min_by(|a, b| (a.0 - t).abs().total_cmp(&(b.0 - t).abs()))
            .expect("not empty");
        let s = read(path)?;
        // `ω_z` (2D: the xy-plane) or `ω_y at y = 1.25` (3D: the xz-plane through the bell).
        let quantity = s.label.split_whitespace().next().unwrap_or("ω").to_string();
        let vertical = if quantity == "ω_y" { "z [L]" } else { "y [L]" };
        let plot = FieldPlot {
            title: format!("{about}: {}, t = {ts:.2} s", s.label),
            x_label: "x [L]".into(),
            y_label: vertical.into(),
            bar_label: format!("vorticity {quantity} [1/s]"),
            nx: s.na,
            ny: s.nb,
            extent: s.extent,
            values: s.values.iter().map(|&v| v as f64).collect(),
            clip: None,
            overlays: s
                .outline
                .iter()
                .map(|l| l.iter().map(|p| (p[0], p[1])).collect())
                .collect(),
        };
        let stem = out.join(format!("{name}-t{ts:.3}"));
        let (png, _) = render_field(&plot, &stem).map_err(|e| e.to_string())?;
        files.push(png);
    }
    Ok(files)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_snapshot_reads_back_as_written() {
        let dir = std::env::temp_dir().join(format!("jb-fields-{}", std::process::id()));
        let s = FieldSlice {
            t: 1.25,
            label: "vorticity ω_z".into(),
            na: 3,
            nb: 2,
            extent: [0.0, 3.0, 0.0, 2.0],
            values: vec![1.0, -2.0, 3.5, 0.0, 1e-3, -7.0],
            outline: vec![vec![[0.5, 0.5], [1.5, 1.0]]],
        };
        write(&dir, 42, &s).unwrap();
        let l = list(&dir);
        assert_eq!(l.len(), 1);
        assert_eq!(l[0].0, 1.25);
        assert_eq!(read(&l[0].1).unwrap(), s);
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
