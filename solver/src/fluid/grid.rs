//! The periodic staggered (MAC) grid in two or three dimensions, optionally bounded by
//! mirror planes along the axes other than the last ([`Grid::with_mirrors`]).
//!
//! Cell `(i, j, k)` is the box `[i hx, (i+1) hx) × [j hy, (j+1) hy) × [k hz, (k+1) hz)`.
//! Pressure lives at cell centres. Velocity component `d` lives on the faces normal
//! to axis `d`: the value with index `(i, j, k)` sits on the *lower* face of cell
//! `(i, j, k)`, i.e. at coordinate `i h_d` along axis `d` and at the cell centre
//! along the other axes. All fields use the same linear layout, x fastest.

use serde::{Deserialize, Serialize};

/// The regularised delta function that spreads forces and interpolates velocities
/// (its weights: [`crate::coupling::delta`]).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Kernel {
    /// Peskin's four-point function ([`crate::coupling::delta::phi`]) along every axis, for every component.
    #[default]
    Ib4,
    /// The composite B-spline kernel (docs/model-notes.md, "A divergence-free
    /// interpolation"): velocity component `d` is weighted by the cubic B-spline along
    /// axis `d` and by the quadratic one along the others. Since `B₃' (s) = B₂(s + ½) −
    /// B₂(s − ½)`, the interpolated velocity's divergence is the quadratic B-spline
    /// interpolation of the MAC divergence: zero at every point for a projected field,
    /// so an immersed body keeps its volume by its kinematics. 3D only.
    CompositeBspline,
}

impl Kernel {
    /// Whether this is Peskin's four-point kernel (the default, left out of serialised
    /// grids and parameters).
    pub fn is_ib4(&self) -> bool {
        *self == Kernel::Ib4
    }
}

/// A periodic box `[0, Lx) × [0, Ly) (× [0, Lz))` split into `Nx × Ny (× Nz)` cells.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Grid {
    dim: usize,
    n: [usize; 3],
    len: [f64; 3],
    /// Axes bounded by mirror (symmetry) planes at `0` and `L` instead of periodic: see
    /// [`Grid::with_mirrors`]. Left out of serialised grids when none is set, so a
    /// periodic grid serialises as it always has.
    #[serde(default, skip_serializing_if = "no_mirror")]
    mirror: [bool; 3],
    /// The delta kernel of spreading and interpolation on this grid ([`Grid::with_kernel`]).
    /// Left out of serialised grids while Peskin's.
    #[serde(default, skip_serializing_if = "Kernel::is_ib4")]
    kernel: Kernel,
}

fn no_mirror(m: &[bool; 3]) -> bool {
    !m.iter().any(|&b| b)
}

/// Errors in a grid description.
#[derive(Debug, Clone, PartialEq)]
pub enum GridError {
    /// Only 2 and 3 dimensions are supported.
    Dimension(usize),
    /// Every axis needs at least 4 cells (the delta kernel is 4 cells wide) and an even count
    /// (the real-to-complex FFT halves the x axis).
    Cells(usize),
    /// Lengths must be positive and finite.
    Length(f64),
    /// A mirror axis must be one of the first `dim − 1`: the last axis (the one the
    /// bodies swim along) stays periodic, which the transforms need.
    MirrorAxis(usize),
}

impl std::fmt::Display for GridError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            GridError::Dimension(d) => write!(f, "grid dimension must be 2 or 3, got {d}"),
            GridError::Cells(n) => {
                write!(f, "cell counts must be even and at least 4, got {n}")
            }
            GridError::Length(l) => write!(f, "box lengths must be positive and finite, got {l}"),
            GridError::MirrorAxis(a) => write!(
                f,
                "axis {a} cannot be a mirror axis: only axes before the last (the swimming axis) can"
            ),
        }
    }
}

impl std::error::Error for GridError {}

impl Grid {
    /// A 2D grid of `nx × ny` cells over `lx × ly`.
    pub fn new_2d(nx: usize, ny: usize, lx: f64, ly: f64) -> Result<Self, GridError> {
        Self::new(&[nx, ny], &[lx, ly])
    }

    /// A 3D grid of `nx × ny × nz` cells over `lx × ly × lz`.
    pub fn new_3d(n: [usize; 3], len: [f64; 3]) -> Result<Self, GridError> {
        Self::new(&n, &len)
    }

    /// A grid with `n.len()` (2 or 3) axes.
    pub fn new(n: &[usize], len: &[f64]) -> Result<Self, GridError> {
        let dim = n.len();
        if !(2..=3).contains(&dim) || len.len() != dim {
            return Err(GridError::Dimension(dim));
        }
        let mut nn = [1usize; 3];
        let mut ll = [1.0f64; 3];
        for a in 0..dim {
            if n[a] < 4 || !n[a].is_multiple_of(2) {
                return Err(GridError::Cells(n[a]));
            }
            if !(len[a].is_finite() && len[a] > 0.0) {
                return Err(GridError::Length(len[a]));
            }
            nn[a] = n[a];
            ll[a] = len[a];
        }
        Ok(Grid {
            dim,
            n: nn,
            len: ll,
            mirror: [false; 3],
            kernel: Kernel::Ib4,
        })
    }

    /// The same grid, spreading and interpolating with `kernel` (the composite B-spline
    /// kernel is 3D only).
    pub fn with_kernel(mut self, kernel: Kernel) -> Result<Self, GridError> {
        if kernel != Kernel::Ib4 && self.dim != 3 {
            return Err(GridError::Dimension(self.dim));
        }
        self.kernel = kernel;
        Ok(self)
    }

    /// The delta kernel of spreading and interpolation.
    #[inline]
    pub fn kernel(&self) -> Kernel {
        self.kernel
    }

    /// The same cells with mirror (symmetry) planes bounding the axes set in `axes`, at
    /// coordinate `0` and `L` of each: a field is continued across them by reflection,
    /// the velocity component normal to the plane odd (zero on it), the others and the
    /// pressure even. Such a box is one half (or quarter) of a periodic box of twice the
    /// length along each mirror axis, for flows with that symmetry.
    pub fn with_mirrors(mut self, axes: [bool; 3]) -> Result<Self, GridError> {
        for (a, &m) in axes.iter().enumerate() {
            if m && a + 1 >= self.dim {
                return Err(GridError::MirrorAxis(a));
            }
        }
        self.mirror = axes;
        Ok(self)
    }

    /// Which axes are bounded by mirror planes (see [`Grid::with_mirrors`]).
    #[inline]
    pub fn mirror(&self) -> [bool; 3] {
        self.mirror
    }

    /// Whether any axis is a mirror axis.
    #[inline]
    pub fn has_mirror(&self) -> bool {
        !no_mirror(&self.mirror)
    }

    /// Number of spatial dimensions (2 or 3).
    #[inline]
    pub fn dim(&self) -> usize {
        self.dim
    }

    /// Cells per axis; the third entry is 1 in 2D.
    #[inline]
    pub fn n(&self) -> [usize; 3] {
        self.n
    }

    /// Box length per axis; the third entry is 1 in 2D.
    #[inline]
    pub fn len(&self) -> [f64; 3] {
        self.len
    }

    /// Grid spacing per axis.
    #[inline]
    pub fn h(&self) -> [f64; 3] {
        [
            self.len[0] / self.n[0] as f64,
            self.len[1] / self.n[1] as f64,
            self.len[2] / self.n[2] as f64,
        ]
    }

    /// The smallest spacing over the active axes.
    pub fn h_min(&self) -> f64 {
        let h = self.h();
        h[..self.dim].iter().cloned().fold(f64::INFINITY, f64::min)
    }

    /// Volume (area in 2D) of one cell.
    pub fn cell_volume(&self) -> f64 {
        self.h()[..self.dim].iter().product()
    }

    /// Number of cells, which is also the length of every scalar field.
    #[inline]
    pub fn cells(&self) -> usize {
        self.n[0] * self.n[1] * self.n[2]
    }

    /// Linear index of cell or face `(i, j, k)`.
    #[inline]
    pub fn index(&self, i: usize, j: usize, k: usize) -> usize {
        i + self.n[0] * (j + self.n[1] * k)
    }

    /// Coordinates of the point where component `comp` of a face field with index
    /// `(i, j, k)` lives (`comp = None` gives the cell centre).
    pub fn position(&self, comp: Option<usize>, i: usize, j: usize, k: usize) -> [f64; 3] {
        let h = self.h();
        let idx = [i, j, k];
        let mut x = [0.0; 3];
        for a in 0..self.dim {
            let shift = if comp == Some(a) { 0.0 } else { 0.5 };
            x[a] = (idx[a] as f64 + shift) * h[a];
        }
        x
    }

    /// A new zeroed field (one value per cell or face).
    pub fn zeros(&self) -> Vec<f64> {
        vec![0.0; self.cells()]
    }

    /// A zeroed staggered vector field: one array per component.
    pub fn zeros_vector(&self) -> Vec<Vec<f64>> {
        (0..self.dim).map(|_| self.zeros()).collect()
    }

    /// Fills component `comp` of a face field (or a cell field, `comp = None`) from a function
    /// of position.
    pub fn sample(&self, comp: Option<usize>, f: impl Fn([f64; 3]) -> f64) -> Vec<f64> {
        let [nx, ny, nz] = self.n;
        let mut out = Vec::with_capacity(self.cells());
        for k in 0..nz {
            for j in 0..ny {
                for i in 0..nx {
                    out.push(f(self.position(comp, i, j, k)));
                }
            }
        }
        out
    }
}

/// `m mod p` in `0 … p − 1`. Stencils reach at most a period past either end, so two
/// compares nearly always do what the division of `rem_euclid` would (a 64-bit division
/// per neighbour row was a tenth of the fluid step's sweep).
#[inline(always)]
fn wrap(m: i64, p: i64) -> i64 {
    if (0..p).contains(&m) {
        m
    } else if (-p..0).contains(&m) {
        m + p
    } else if (p..2 * p).contains(&m) {
        m - p
    } else {
        m.rem_euclid(p)
    }
}

/// The stored value standing for lattice point `m` along an axis of `n` cells: its index
/// and the sign it carries. A periodic axis wraps (sign 1). A mirror axis reflects about
/// the planes at `0` and `n` (the extended field has period `2n`): the face lattice of the
/// component normal to the planes (`odd`) changes sign, and on a plane itself it is zero
/// (sign 0); a centre lattice (`!odd`) is even about both planes.
#[inline(always)]
pub(crate) fn image(m: i64, n: usize, mirror: bool, odd: bool) -> (usize, f64) {
    let n = n as i64;
    if !mirror {
        return (wrap(m, n) as usize, 1.0);
    }
    let r = wrap(m, 2 * n);
    if r < n {
        if odd && r == 0 {
            (0, 0.0)
        } else {
            (r as usize, 1.0)
        }
    } else if odd {
        if r == n {
            (0, 0.0)
        } else {
            ((2 * n - r) as usize, -1.0)
        }
    } else {
        ((2 * n - 1 - r) as usize, 1.0)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rejects_bad_grids() {
        assert_eq!(Grid::new_2d(3, 8, 1.0, 1.0), Err(GridError::Cells(3)));
        assert_eq!(Grid::new_2d(8, 8, 0.0, 1.0), Err(GridError::Length(0.0)));
        assert_eq!(Grid::new(&[8], &[1.0]), Err(GridError::Dimension(1)));
    }

    #[test]
    fn staggered_positions() {
        let g = Grid::new_2d(4, 8, 2.0, 1.0).unwrap();
        assert_eq!(g.h(), [0.5, 0.125, 1.0]);
        assert_eq!(g.position(Some(0), 1, 2, 0), [0.5, 0.3125, 0.0]);
        assert_eq!(g.position(Some(1), 1, 2, 0), [0.75, 0.25, 0.0]);
        assert_eq!(g.position(None, 1, 2, 0), [0.75, 0.3125, 0.0]);
        assert_eq!(g.cells(), 32);
        assert!((g.cell_volume() - 0.0625).abs() < 1e-15);
    }

    #[test]
    fn mirror_images_reflect_with_parity() {
        // Centres of 4 cells: ... 1 0 | 0 1 2 3 | 3 2 ...
        let even: Vec<(usize, f64)> = (-2..6).map(|m| image(m, 4, true, false)).collect();
        let want = [1, 0, 0, 1, 2, 3, 3, 2].map(|i| (i, 1.0));
        assert_eq!(even, want);
        // Faces: u(-m) = -u(m), zero on the planes at 0 and 4.
        let odd: Vec<(usize, f64)> = (-2..7).map(|m| image(m, 4, true, true)).collect();
        let want = [
            (2, -1.0),
            (1, -1.0),
            (0, 0.0),
            (1, 1.0),
            (2, 1.0),
            (3, 1.0),
            (0, 0.0),
            (3, -1.0),
            (2, -1.0),
        ];
        assert_eq!(odd, want);
        assert_eq!(image(-1, 4, false, true), (3, 1.0));
        let g = Grid::new_3d([4, 4, 4], [1.0; 3]).unwrap();
        assert!(g.clone().with_mirrors([true, true, false]).is_ok());
        assert!(g.with_mirrors([false, false, true]).is_err());
    }
}
