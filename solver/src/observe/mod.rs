//! Sampling observables during a run, without the solver knowing where they go.
//!
//! A [`Recorder`] holds named columns, each a function of the simulation, and samples them
//! every `interval` steps into an in-memory table that the caller writes wherever it likes.
//!
//! [`vorticity`] computes the MAC velocity's vorticity and planar cuts of an FE body, for snapshots.

pub mod vorticity;

use crate::integrator::{Observer, Simulation};
use crate::structure::Immersed;

/// One named observable.
pub type Column<S, const D: usize> = (String, Box<dyn Fn(&Simulation<S, D>) -> f64>);

/// Samples named scalar observables every `interval` steps.
pub struct Recorder<S: Immersed<D>, const D: usize> {
    interval: u64,
    columns: Vec<Column<S, D>>,
    rows: Vec<Vec<f64>>,
}

impl<S: Immersed<D>, const D: usize> Recorder<S, D> {
    /// A recorder sampling every `interval` steps; time and step are always recorded.
    pub fn new(interval: u64) -> Self {
        Recorder {
            interval: interval.max(1),
            columns: Vec::new(),
            rows: Vec::new(),
        }
    }

    /// Adds a column.
    pub fn column(mut self, name: &str, f: impl Fn(&Simulation<S, D>) -> f64 + 'static) -> Self {
        self.columns.push((name.to_string(), Box::new(f)));
        self
    }

    /// Column names, starting with `t` and `step`.
    pub fn header(&self) -> Vec<String> {
        let mut h = vec!["t".to_string(), "step".to_string()];
        h.extend(self.columns.iter().map(|(n, _)| n.clone()));
        h
    }

    /// The samples so far, one row per sample, in header order.
    pub fn rows(&self) -> &[Vec<f64>] {
        &self.rows
    }

    /// The samples of one column by name.
    pub fn series(&self, name: &str) -> Option<Vec<f64>> {
        let idx = self.header().iter().position(|h| h == name)?;
        Some(self.rows.iter().map(|r| r[idx]).collect())
    }
}

impl<S: Immersed<D>, const D: usize> Observer<S, D> for Recorder<S, D> {
    fn observe(&mut self, sim: &Simulation<S, D>) {
        let mut row = Vec::with_capacity(self.columns.len() + 2);
        row.push(sim.time());
        row.push(sim.steps() as f64);
        row.extend(self.columns.iter().map(|(_, f)| f(sim)));
        self.rows.push(row);
    }

    fn interval(&self) -> u64 {
        self.interval
    }
}

/// Keeps copies of the marker positions every `interval` steps (for plots of the
/// structure's shape over time).
pub struct Snapshots<const D: usize> {
    interval: u64,
    /// Times of the snapshots.
    pub times: Vec<f64>,
    /// Positions at those times.
    pub positions: Vec<Vec<[f64; D]>>,
}

impl<const D: usize> Snapshots<D> {
    /// Snapshots every `interval` steps.
    pub fn new(interval: u64) -> Self {
        Snapshots {
            interval: interval.max(1),
            times: Vec::new(),
            positions: Vec::new(),
        }
    }
}

impl<S: Immersed<D>, const D: usize> Observer<S, D> for Snapshots<D> {
    fn observe(&mut self, sim: &Simulation<S, D>) {
        self.times.push(sim.time());
        self.positions.push(sim.positions().to_vec());
    }

    fn interval(&self) -> u64 {
        self.interval
    }
}

/// Signed area enclosed by a closed polygon (positive if counter-clockwise).
pub fn enclosed_area(points: &[[f64; 2]]) -> f64 {
    let n = points.len();
    let mut a = 0.0;
    for q in 0..n {
        let p = points[q];
        let r = points[(q + 1) % n];
        a += p[0] * r[1] - r[0] * p[1];
    }
    0.5 * a
}

/// Centroid of a set of points.
pub fn centroid<const D: usize>(points: &[[f64; D]]) -> [f64; D] {
    let mut c = [0.0; D];
    for p in points {
        for d in 0..D {
            c[d] += p[d];
        }
    }
    c.map(|v| v / points.len().max(1) as f64)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn polygon_area_of_unit_square() {
        let sq = [[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]];
        assert!((enclosed_area(&sq) - 1.0).abs() < 1e-15);
        assert_eq!(centroid(&sq), [0.5, 0.5]);
    }
}
