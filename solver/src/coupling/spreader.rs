//! [`Spreader`]: 3D spreading in parallel slabs, with sums in an order that does not
//! depend on the thread count, and work space kept between calls.

use super::lattice::Lattice;
use super::spreading::{field_pointers, spread_markers};
use crate::fluid::grid::Grid;

/// Thickness of a spreading slab in cells: a marker's support spans 5 planes of the two
/// lattices (`⌊x_a/h⌋ − 2 … ⌊x_a/h⌋ + 2` along the slab axis `a`), so markers of slabs two
/// apart never share a plane once a slab is at least 4 thick. Four gives the most slabs,
/// so the few that a bell crosses still share out over the threads.
const SLAB: usize = 4;

/// Parallel spreading in 3D with a result that does not depend on the number of threads.
///
/// Markers are bucketed into slabs of `SLAB` planes across one axis (the slab count is
/// even, the last slab taking the remainder). The even slabs are spread first, each by
/// one task, then the odd ones: within a colour no two slabs touch a common plane, and
/// every grid value receives its sums in the same order — its even slab's markers in list
/// order, then its odd slab's — whether one thread runs them or many.
///
/// The axis is the one whose fullest slab holds the fewest markers, chosen from the
/// markers alone (never from the thread count, which would change the sums' order). A
/// colour can go no faster than its fullest slab: across z a bell's dome piles 110k of
/// its 319k L/32 points into two slabs, across x they spread over ten. The buckets are
/// work space kept between calls, so a step allocates nothing.
#[derive(Debug, Default)]
pub struct Spreader {
    slab_of: Vec<u16>,
    order: Vec<u32>,
    starts: Vec<usize>,
    cursor: Vec<usize>,
    counts: [Vec<usize>; 3],
    axis: usize,
    forced_axis: Option<usize>,
}

/// A pointer that may cross threads: the slabs of one colour write disjoint planes.
#[derive(Clone, Copy)]
struct Planes([*mut f64; 3]);
// SAFETY: see `Spreader::spread`; tasks of one colour write disjoint sets of planes.
unsafe impl Send for Planes {}
unsafe impl Sync for Planes {}

impl Planes {
    /// The pointers (a method, so that closures capture the whole `Planes`, which is
    /// `Send`, and not its field).
    fn get(self) -> [*mut f64; 3] {
        self.0
    }
}

/// Slots of the slab order that the chunks of the counting sort fill in parallel.
#[derive(Clone, Copy)]
struct OrderSlots(*mut u32);
// SAFETY: see `Spreader::spread`; the chunks write disjoint slots.
unsafe impl Send for OrderSlots {}
unsafe impl Sync for OrderSlots {}

impl OrderSlots {
    /// The pointer (a method, so that closures capture the whole `OrderSlots`).
    fn get(self) -> *mut u32 {
        self.0
    }
}

/// The slab of lattice coordinate `g = x / h` (computed as the stencils compute it, so
/// that a marker's slab and its stencil's planes agree to the bit) along an axis of `n`
/// planes. Across a mirror plane a marker is clamped into the box, not wrapped: one a
/// round-off outside the plane at 0 folds its stencil onto planes 0 … 2, which slab 0
/// owns, not the last.
#[inline(always)]
fn slab_index(g: f64, n: usize, mirror: bool, slabs: usize) -> u16 {
    let plane = if (0.0..n as f64).contains(&g) {
        g as usize
    } else if mirror {
        g.floor().clamp(0.0, (n - 1) as f64) as usize
    } else {
        g.floor().rem_euclid(n as f64) as usize
    };
    (plane / SLAB).min(slabs - 1) as u16
}

/// Markers per task of the slab bucketing: a fixed size, so that the work does not
/// depend on the thread count.
const BUCKET_CHUNK: usize = 8192;

/// The slab axis is chosen from every `AXIS_SAMPLE`-th marker: a fixed sample, a sixteenth
/// of the bucketing's cost, which tells a dome's pile-up from an even spread as well.
const AXIS_SAMPLE: usize = 16;

impl Spreader {
    /// Empty work space.
    pub fn new() -> Self {
        Self::default()
    }

    /// The axis of the last [`Spreader::spread`] (0 = x, 1 = y, 2 = z).
    pub fn axis(&self) -> usize {
        self.axis
    }

    /// Slabs across `axis` whatever the markers (for benchmarks that compare the axes).
    #[doc(hidden)]
    pub fn force_axis(&mut self, axis: Option<usize>) {
        self.forced_axis = axis;
    }

    /// Adds `S F` to `f` as [`spread`] does, in the slab order described above.
    ///
    /// [`spread`]: crate::coupling::spread
    pub fn spread(
        &mut self,
        grid: &Grid,
        points: &[[f64; 3]],
        forces: &[[f64; 3]],
        f: &mut [Vec<f64>],
    ) {
        let lat = Lattice::of(grid);
        use rayon::prelude::*;
        assert_eq!(grid.dim(), 3);
        assert_eq!(points.len(), forces.len());
        let n = grid.n();
        let mirror = grid.mirror();
        let slabs3 = n.map(|n| (n / SLAB) & !1);
        let planes = Planes(field_pointers(grid, f));
        let inv_vol = 1.0 / grid.cell_volume();
        if slabs3.iter().all(|&k| k < 2) || slabs3.iter().any(|&k| k > u16::MAX as usize) {
            // SAFETY: as in `spread`.
            unsafe { spread_markers(&lat, points, forces, None, inv_vol, planes.0) };
            return;
        }
        // The axis from every `AXIS_SAMPLE`-th marker (a fixed sample: the choice depends on the
        // markers alone), then the slabs of all of them across it.
        let slab = |x: &[f64; 3], a: usize| {
            slab_index(x[a] * lat.inv_h[a], n[a], mirror[a], slabs3[a]) as usize
        };
        for (a, counts) in self.counts.iter_mut().enumerate() {
            counts.clear();
            counts.resize(slabs3[a].max(1), 0);
            if slabs3[a] >= 2 && a > 0 {
                for x in points.iter().step_by(AXIS_SAMPLE) {
                    counts[slab(x, a)] += 1;
                }
            }
        }
        // z or y (ties to z): slabs across x write a few cells of every row, and their
        // edges share cache lines, which measured slower on the bell than y's at equal
        // balance. Only a box too thin in y and z for two slabs takes x.
        let fullest = |a: usize| self.counts[a].iter().copied().max().unwrap_or(0);
        let usable = |a: usize| slabs3[a] >= 2 && self.forced_axis.is_none_or(|f| f == a);
        let axis = [2, 1]
            .into_iter()
            .filter(|&a| usable(a))
            .min_by_key(|&a| fullest(a))
            .or_else(|| [2, 1, 0].into_iter().find(|&a| usable(a)))
            .expect("an axis of at least two slabs");
        self.axis = axis;
        let slabs = slabs3[axis];
        // A stable counting sort by slab, in chunks of a fixed size (so the same for any
        // thread count; its results are integers): each chunk's slabs and counts, then
        // each chunk's place in every slab, then each chunk's scatter into `order`.
        let chunks = points.len().div_ceil(BUCKET_CHUNK);
        self.slab_of.resize(points.len(), 0);
        self.cursor.clear();
        self.cursor.resize(chunks * slabs, 0);
        points
            .par_chunks(BUCKET_CHUNK)
            .zip(self.slab_of.par_chunks_mut(BUCKET_CHUNK))
            .zip(self.cursor.par_chunks_mut(slabs))
            .for_each(|((x, k), count)| {
                for (x, k) in x.iter().zip(k) {
                    let s = slab(x, axis);
                    *k = s as u16;
                    count[s] += 1;
                }
            });
        self.starts.clear();
        self.starts.resize(slabs + 1, 0);
        for k in 0..slabs {
            let mut at = self.starts[k];
            for c in 0..chunks {
                let count = self.cursor[c * slabs + k];
                self.cursor[c * slabs + k] = at;
                at += count;
            }
            self.starts[k + 1] = at;
        }
        self.order.resize(points.len(), 0);
        let order = OrderSlots(self.order.as_mut_ptr());
        self.slab_of
            .par_chunks(BUCKET_CHUNK)
            .zip(self.cursor.par_chunks_mut(slabs))
            .enumerate()
            .for_each(|(c, (k, cursor))| {
                for (i, &k) in k.iter().enumerate() {
                    let slot = &mut cursor[k as usize];
                    // SAFETY: the cursors of all chunks and slabs run over disjoint
                    // ranges of `order` (the prefix sums above), inside its length.
                    unsafe { *order.get().add(*slot) = (c * BUCKET_CHUNK + i) as u32 };
                    *slot += 1;
                }
            });
        let order = &self.order;
        let starts = &self.starts;
        for colour in 0..2 {
            (0..slabs / 2).into_par_iter().for_each(|j| {
                let k = 2 * j + colour;
                let slab = Some(&order[starts[k]..starts[k + 1]]);
                // SAFETY: the markers of slab k (planes kS … (k + 1)S − 1 across the axis,
                // the last slab to n − 1) write planes kS − 2 … (k + 1)S + 1 (mod n, or
                // folded back inside the box across a mirror plane); the other slabs of
                // this colour begin S − 3 > 0 planes beyond, so no two tasks touch one
                // value.
                unsafe { spread_markers(&lat, points, forces, slab, inv_vol, planes.get()) };
            });
        }
    }
}
