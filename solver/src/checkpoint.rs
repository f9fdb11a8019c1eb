//! Complete, bit-exact snapshots of a simulation.
//!
//! A checkpoint holds everything a step reads that is not rebuilt from the run's
//! configuration: time, step count, node positions and velocities, the face velocities
//! and the previous convection term. A run restored from it continues bit for bit as if never stopped.
//!
//! File layout (little endian): the magic `JBCKPT01`, a JSON header (length-prefixed),
//! the arrays (count, then each as length + f64 values), and a SHA-256 of all preceding
//! bytes. Files are written to a temporary name, synced and renamed, so a crash leaves
//! either the old checkpoint or the new one, never half of one.

use crate::fluid::FluidState;
use crate::integrator::Simulation;
use crate::structure::Immersed;
use serde::{Deserialize, Serialize};
use sha2::{Digest, Sha256};
use std::io::Write;
use std::path::Path;

const MAGIC: &[u8; 8] = b"JBCKPT01";

/// Why a checkpoint could not be used.
#[derive(Debug)]
pub enum CheckpointError {
    /// Reading or writing failed.
    Io(std::io::Error),
    /// The file is not a checkpoint, is truncated or fails its checksum.
    Corrupt(String),
    /// The checkpoint belongs to a different configuration or shape of problem.
    Mismatch(String),
}

impl std::fmt::Display for CheckpointError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            CheckpointError::Io(e) => write!(f, "checkpoint I/O: {e}"),
            CheckpointError::Corrupt(m) => write!(f, "corrupt checkpoint: {m}"),
            CheckpointError::Mismatch(m) => write!(f, "checkpoint does not match this run: {m}"),
        }
    }
}

impl std::error::Error for CheckpointError {}

impl From<std::io::Error> for CheckpointError {
    fn from(e: std::io::Error) -> Self {
        CheckpointError::Io(e)
    }
}

#[derive(Serialize, Deserialize)]
struct Header {
    dim: usize,
    cells: usize,
    nodes: usize,
    time: f64,
    step: u64,
    have_prev: bool,
    /// The current step and the one before it (checkpoints before adaptive steps have
    /// neither: their step was constant, so both equal the run's configured step).
    #[serde(default)]
    dt: Option<f64>,
    #[serde(default)]
    dt_prev: Option<f64>,
    config: String,
    /// Whether the node velocities follow the positions (checkpoints before the implicit
    /// coupling have none: their velocities are interpolated on restore).
    #[serde(default)]
    velocities: bool,
    /// Opaque state of the caller (e.g. a scene's running measurements), as JSON.
    #[serde(default)]
    extra: String,
    /// Whole cells the box has been shifted by per axis (a frame following the body);
    /// absent while it has not moved.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    shift: Option<Vec<i64>>,
}

/// Writes `sim` to `path` atomically. `config` identifies the run's configuration (e.g. a
/// hash of its spec); [`load`] refuses a checkpoint whose `config` differs.
pub fn save<S: Immersed<D>, const D: usize>(
    sim: &Simulation<S, D>,
    path: &Path,
    config: &str,
) -> Result<(), CheckpointError> {
    save_with_extra(sim, path, config, "")
}

/// As [`save`], with `extra` (the caller's own state, e.g. its observers) stored beside
/// the simulation and covered by the same checksum; [`load_with_extra`] returns it.
pub fn save_with_extra<S: Immersed<D>, const D: usize>(
    sim: &Simulation<S, D>,
    path: &Path,
    config: &str,
    extra: &str,
) -> Result<(), CheckpointError> {
    let state = sim.fluid().state();
    let header = Header {
        dim: D,
        cells: sim.grid().cells(),
        nodes: sim.positions().len(),
        time: sim.time(),
        step: sim.steps(),
        have_prev: state.have_prev,
        dt: Some(sim.params().dt),
        dt_prev: Some(state.dt_prev),
        config: config.to_string(),
        velocities: true,
        extra: extra.to_string(),
        shift: sim
            .shift()
            .iter()
            .any(|&c| c != 0)
            .then(|| sim.shift().to_vec()),
    };
    let mut buf = Vec::new();
    buf.extend_from_slice(MAGIC);
    let h = serde_json::to_vec(&header).expect("header serialises");
    buf.extend_from_slice(&(h.len() as u64).to_le_bytes());
    buf.extend_from_slice(&h);
    let flat_x: Vec<f64> = sim.positions().iter().flatten().copied().collect();
    let flat_v: Vec<f64> = sim.node_velocities().iter().flatten().copied().collect();
    let arrays: Vec<&[f64]> = state
        .u
        .iter()
        .chain(&state.conv_prev)
        .map(|v| v.as_slice())
        .chain([flat_x.as_slice(), flat_v.as_slice()])
        .collect();
    buf.extend_from_slice(&(arrays.len() as u64).to_le_bytes());
    for a in arrays {
        buf.extend_from_slice(&(a.len() as u64).to_le_bytes());
        for v in a {
            buf.extend_from_slice(&v.to_le_bytes());
        }
    }
    let sum = Sha256::digest(&buf);
    buf.extend_from_slice(&sum);
    write_atomically(path, &buf)?;
    Ok(())
}

/// Writes `bytes` to `path` atomically and durably: a temporary file beside it (named by
/// the process, so two writers of one path never share it), fsync, rename, fsync of the
/// directory; the directory is created if missing. A crash leaves the old file or the new
/// one, never a mix. The one atomic writer of both crates (checkpoints, results, series,
/// progress, field snapshots).
pub fn write_atomically(path: &Path, bytes: &[u8]) -> std::io::Result<()> {
    // An error names the file: "Permission denied" alone does not say where.
    let at = |p: &Path| {
        let p = p.to_path_buf();
        move |e: std::io::Error| std::io::Error::new(e.kind(), format!("{}: {e}", p.display()))
    };
    let dir = match path.parent() {
        Some(d) if !d.as_os_str().is_empty() => d,
        _ => Path::new("."),
    };
    std::fs::create_dir_all(dir).map_err(at(dir))?;
    let tmp = dir.join(format!(
        ".{}.tmp{}",
        path.file_name().and_then(|n| n.to_str()).unwrap_or("file"),
        std::process::id()
    ));
    let written = (|| {
        let mut f = std::fs::File::create(&tmp)?;
        f.write_all(bytes)?;
        f.sync_all()
    })();
    if let Err(e) = written {
        // A full disk leaves no half-written temporary file behind.
        let _ = std::fs::remove_file(&tmp);
        return Err(at(path)(e));
    }
    std::fs::rename(&tmp, path).map_err(at(path))?;
    if let Ok(d) = std::fs::File::open(dir) {
        let _ = d.sync_all();
    }
    Ok(())
}

struct Reader<'a> {
    b: &'a [u8],
    pos: usize,
}

impl Reader<'_> {
    fn take(&mut self, n: usize) -> Result<&[u8], CheckpointError> {
        if self.pos + n > self.b.len() {
            return Err(CheckpointError::Corrupt("truncated".into()));
        }
        let s = &self.b[self.pos..self.pos + n];
        self.pos += n;
        Ok(s)
    }
    fn u64(&mut self) -> Result<u64, CheckpointError> {
        Ok(u64::from_le_bytes(self.take(8)?.try_into().unwrap()))
    }
}

/// Restores `sim` from a checkpoint written by [`save`] for the same `config`.
pub fn load<S: Immersed<D>, const D: usize>(
    sim: &mut Simulation<S, D>,
    path: &Path,
    config: &str,
) -> Result<(), CheckpointError> {
    load_with_extra(sim, path, config).map(|_| ())
}

/// As [`load`], returning the `extra` state stored by [`save_with_extra`].
pub fn load_with_extra<S: Immersed<D>, const D: usize>(
    sim: &mut Simulation<S, D>,
    path: &Path,
    config: &str,
) -> Result<String, CheckpointError> {
    let bytes = std::fs::read(path)?;
    if bytes.len() < MAGIC.len() + 32 || &bytes[..8] != MAGIC {
        return Err(CheckpointError::Corrupt(
            "not a jellybatch checkpoint".into(),
        ));
    }
    let (body, sum) = bytes.split_at(bytes.len() - 32);
    if Sha256::digest(body).as_slice() != sum {
        return Err(CheckpointError::Corrupt("checksum mismatch".into()));
    }
    let mut r = Reader { b: body, pos: 8 };
    let hlen = r.u64()? as usize;
    let header: Header = serde_json::from_slice(r.take(hlen)?)
        .map_err(|e| CheckpointError::Corrupt(format!("header: {e}")))?;
    if header.config != config {
        return Err(CheckpointError::Mismatch(format!(
            "written for configuration {}, this run is {}",
            header.config, config
        )));
    }
    if header.dim != D
        || header.cells != sim.grid().cells()
        || header.nodes != sim.positions().len()
    {
        return Err(CheckpointError::Mismatch(format!(
            "shape {}D/{} cells/{} nodes, this run {}D/{}/{}",
            header.dim,
            header.cells,
            header.nodes,
            D,
            sim.grid().cells(),
            sim.positions().len()
        )));
    }
    let count = r.u64()? as usize;
    let expected = 2 * D + 1 + usize::from(header.velocities);
    if count != expected {
        return Err(CheckpointError::Corrupt(format!(
            "{count} arrays, expected {expected}"
        )));
    }
    let mut arrays = Vec::with_capacity(count);
    for _ in 0..count {
        let len = r.u64()? as usize;
        let raw = r.take(len * 8)?;
        arrays.push(
            raw.chunks_exact(8)
                .map(|c| f64::from_le_bytes(c.try_into().unwrap()))
                .collect::<Vec<f64>>(),
        );
    }
    let flat_v = header.velocities.then(|| arrays.pop().unwrap());
    let flat_x = arrays.pop().unwrap();
    if flat_x.len() != header.nodes * D
        || flat_v.as_ref().is_some_and(|v| v.len() != header.nodes * D)
        || arrays.iter().any(|a| a.len() != header.cells)
    {
        return Err(CheckpointError::Corrupt("array sizes".into()));
    }
    let conv_prev = arrays.split_off(D);
    let nodes = |flat: Vec<f64>| -> Vec<[f64; D]> {
        flat.chunks_exact(D)
            .map(|c| std::array::from_fn(|d| c[d]))
            .collect()
    };
    let x = nodes(flat_x);
    let velocities = flat_v.map(nodes);
    let dt = header.dt.unwrap_or(sim.params().dt);
    sim.restore_raw(
        header.time,
        header.step,
        x,
        FluidState {
            u: arrays,
            conv_prev,
            have_prev: header.have_prev,
            dt_prev: header.dt_prev.unwrap_or(dt),
        },
        velocities,
    );
    sim.set_dt(dt);
    let mut shift = [0i64; D];
    if let Some(saved) = &header.shift {
        if saved.len() != D {
            return Err(CheckpointError::Corrupt("shift".into()));
        }
        shift.copy_from_slice(saved);
    }
    sim.set_shift(shift);
    Ok(header.extra)
}
