//! The grid as a stencil sees it, and the arithmetic of a stencil's runs of lattice
//! indices: wrapped around the periodic seams, folded back across the mirror planes.

use crate::coupling::delta::Kernel;
use crate::fluid::grid::{image, Grid};

/// What a stencil needs of the grid, read once per call rather than once per marker
/// (`Grid::h` divides).
#[derive(Clone, Copy)]
pub(super) struct Lattice {
    pub(super) n: [i64; 3],
    pub(super) n_f64: [f64; 3],
    pub(super) h: [f64; 3],
    pub(super) inv_h: [f64; 3],
    pub(super) mirror: [bool; 3],
    pub(super) any_mirror: bool,
    pub(super) bspline: bool,
}

impl Lattice {
    pub(super) fn of(grid: &Grid) -> Self {
        let n = grid.n();
        Lattice {
            n: n.map(|v| v as i64),
            n_f64: n.map(|v| v as f64),
            h: grid.h(),
            inv_h: grid.h().map(|h| 1.0 / h),
            mirror: grid.mirror(),
            any_mirror: grid.has_mirror(),
            bspline: grid.kernel() == Kernel::CompositeBspline,
        }
    }
}

/// Whether the run `first … first + 3` reaches a plane of a mirror axis of `n` cells (its
/// face lattice's first point on the plane at 0 counts: it is no degree of freedom).
/// Runs inside the box are already right as [`wrapped_run`] made them.
#[inline(always)]
pub(super) fn crosses(first: i64, n: i64) -> bool {
    first <= 0 || first + 3 >= n
}

/// Folds the run `first, first + 1, …` of a stencil back across the mirror planes of
/// axis `a`: each lattice point beyond a plane is replaced by its image and its weight
/// by the weight times the image's sign (the face lattice, `lattice` 0, is the normal
/// component's: odd, zero on a plane; the centre lattice is even). Spreading and
/// interpolation share the folded stencil, so they stay adjoint; an even fold keeps the
/// sum of the weights, so a tangential unit force still spreads to unit total. A run may
/// then name one point twice, which both loops allow.
#[inline(always)]
pub(super) fn fold(
    lat: &Lattice,
    a: usize,
    lattice: usize,
    first: i64,
    idx: &mut [usize; 4],
    w: &mut [f64; 4],
) {
    for b in 0..4 {
        let (i, sign) = image(first + b as i64, lat.n[a] as usize, true, lattice == 0);
        idx[b] = i;
        w[b] *= sign;
    }
}

/// The four periodic lattice indices `first, first + 1, …` (mod `n`). A marker lies within
/// a period of the box almost always: compares instead of the division `rem_euclid`
/// costs (six per marker).
#[inline(always)]
pub(super) fn wrapped_run(first: i64, n: i64) -> [usize; 4] {
    let mut first = first;
    if first < 0 {
        first += n;
    } else if first >= n {
        first -= n;
    }
    if !(0..n).contains(&first) {
        first = first.rem_euclid(n);
    }
    std::array::from_fn(|b| {
        let v = first + b as i64;
        (if v >= n { v - n } else { v }) as usize
    })
}
