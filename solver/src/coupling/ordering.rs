//! Orders for markers whose own order does not walk the grid: by cell, so that spreading
//! and interpolation touch memory locally.

use crate::fluid::grid::Grid;

/// A permutation that visits `points` cell by cell (z slowest, x fastest), for structures
/// whose own order does not follow the grid.
pub fn cell_order<const D: usize>(grid: &Grid, points: &[[f64; D]]) -> Vec<u32> {
    let (mut keys, mut order) = (Vec::new(), Vec::new());
    cell_order_into(grid, points, &mut keys, &mut order);
    order
}

/// [`cell_order`] into `order`, with `keys` as work space: nothing is allocated once the
/// buffers have grown to the point count. Points in one cell keep their list order.
pub fn cell_order_into<const D: usize>(
    grid: &Grid,
    points: &[[f64; D]],
    keys: &mut Vec<(u64, u32)>,
    order: &mut Vec<u32>,
) {
    let n = grid.n();
    let h = grid.h();
    keys.clear();
    keys.extend(points.iter().enumerate().map(|(q, x)| {
        let mut k = 0u64;
        for a in (0..D).rev() {
            let c = (x[a] / h[a]).floor().rem_euclid(n[a] as f64) as u64;
            k = k * n[a] as u64 + c;
        }
        (k, q as u32)
    }));
    // The index breaks ties, so the unstable (allocation-free) sort is stable here.
    keys.sort_unstable();
    order.clear();
    order.extend(keys.iter().map(|&(_, q)| q));
}
