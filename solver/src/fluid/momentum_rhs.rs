//! The explicit right-hand side of the momentum equation, one velocity component at a time:
//!
//! ```text
//! rhs_d = u_d + Δt/ρ (f_d − ρ N_d^{n+1/2}) + νΔt/2 L u_d
//! ```
//!
//! with `N_d` the conservative centred MAC convection term (Harlow–Welch):
//!
//! ```text
//! N_d = δ_d (ū_d^d)² + Σ_{e≠d} δ_e (ū_d^e ū_e^d)
//! ```
//!
//! (`ū^a` the average of two neighbours along axis `a`). It sums to zero over the periodic
//! box, so convection cannot change the total momentum.
//!
//! [`sweep_cui`] is the upwinded alternative ([`crate::fluid::Advection::Cui`]): the same
//! flux form and the same centred advecting velocities, with the advected `u_d` at each
//! face reconstructed from the upwind side by IBAMR's CUI limiter (cubic upwind
//! interpolation, Waterson & Deconinck 1995; see [`cui`]):
//!
//! ```text
//! N_d = Σ_e δ_e (ū_e^d · u_d^{CUI,e}),   ū_e^d the centred average, as above
//! ```
//!
//! Each face flux is one expression of the same neighbours from either side, so the sum
//! over the box still telescopes to zero (total momentum conserved to round-off). Its
//! stencil reaches two points along each axis, so it has a sweep of its own: the centred
//! path is left exactly as it was.
//!
//! The sweep runs row by row (x fastest). Every point is computed by the same inlined
//! formula through an accessor; interior points address their x neighbours directly, four
//! of them at a time (the formula generic over a lane type, so the same bits), and only
//! the two seam points of each row wrap. Dimension and component are const parameters, so the neighbour offsets are
//! constants. A sweep covers a run of z planes ([`crate::fluid::planes`]), so that several
//! threads can share one.

use crate::fluid::grid::image;
use crate::fluid::planes::PlaneSlices;
use std::ops::{Add, Mul, Sub};

/// Coefficients of one step.
pub(crate) struct RhsCoeffs {
    pub dt_rho: f64,
    pub rho: f64,
    pub half_nu_dt: f64,
    pub w_now: f64,
    pub w_prev: f64,
    pub convection: bool,
    pub inv_h: [f64; 3],
    pub inv_h2: [f64; 3],
    /// Mirror axes ([`crate::fluid::grid::Grid::with_mirrors`]): neighbours beyond a plane are
    /// reflections, the normal component's with a sign.
    pub mirror: [bool; 3],
}

/// What the point formula computes with: one value, or four neighbouring points of a row
/// side by side ([`F4`]). The formula is the same expression tree either way, so the four
/// lanes get the bits one value would.
trait Lane: Copy + Add<Output = Self> + Sub<Output = Self> + Mul<Output = Self> {
    fn splat(v: f64) -> Self;
}

impl Lane for f64 {
    #[inline(always)]
    fn splat(v: f64) -> Self {
        v
    }
}

/// Four neighbouring points of a row: lane-wise IEEE arithmetic, which the compiler turns
/// into vector instructions (it does not vectorise the point loop itself: the row
/// pointers it reads may, as far as it can tell, alias the outputs).
#[derive(Clone, Copy)]
struct F4([f64; 4]);

impl Lane for F4 {
    #[inline(always)]
    fn splat(v: f64) -> Self {
        F4([v; 4])
    }
}

macro_rules! lane_op {
    ($tr:ident, $f:ident, $op:tt) => {
        impl $tr for F4 {
            type Output = F4;
            #[inline(always)]
            fn $f(self, o: F4) -> F4 {
                F4(std::array::from_fn(|l| self.0[l] $op o.0[l]))
            }
        }
    };
}
lane_op!(Add, add, +);
lane_op!(Sub, sub, -);
lane_op!(Mul, mul, *);

/// Laplacian and convection term at one point (or four, see [`Lane`]), through
/// `g(component, ox, oy, oz)`.
#[inline(always)]
fn point<const DIM: usize, const D: usize, T: Lane>(
    g: impl Fn(usize, isize, isize, isize) -> T,
    c: &RhsCoeffs,
) -> (T, T, T) {
    let e = |a: usize| -> [isize; 3] {
        let mut v = [0isize; 3];
        v[a] = 1;
        v
    };
    let k = T::splat;
    let at = |comp: usize, o: [isize; 3]| g(comp, o[0], o[1], o[2]);
    let sub = |a: [isize; 3], b: [isize; 3]| [a[0] - b[0], a[1] - b[1], a[2] - b[2]];
    let neg = |a: [isize; 3]| [-a[0], -a[1], -a[2]];
    let zero = [0isize; 3];
    let uc = at(D, zero);
    let mut lap = k(0.0);
    for a in 0..DIM {
        lap = lap + (at(D, e(a)) - k(2.0) * uc + at(D, neg(e(a)))) * k(c.inv_h2[a]);
    }
    let mut conv = k(0.0);
    if c.convection {
        let ed = e(D);
        let up = k(0.5) * (uc + at(D, ed));
        let um = k(0.5) * (uc + at(D, neg(ed)));
        conv = conv + (up * up - um * um) * k(c.inv_h[D]);
        for a in 0..DIM {
            if a == D {
                continue;
            }
            let ea = e(a);
            let hi = k(0.25) * (at(D, ea) + uc) * (at(a, ea) + at(a, sub(ea, ed)));
            let lo = k(0.25) * (uc + at(D, neg(ea))) * (at(a, zero) + at(a, neg(ed)));
            conv = conv + (hi - lo) * k(c.inv_h[a]);
        }
    }
    (uc, lap, conv)
}

/// The velocity rows around one grid row: `rows[component][oy + 1][oz + 1]`. In 2D the
/// third component repeats the first and the z offsets repeat the row; neither is read.
type Rows<'a> = [[[&'a [f64]; 3]; 3]; 3];

/// The sign each neighbour row carries (−1 or 0 for the normal component's reflection
/// beyond a mirror plane, else 1), indexed as the rows.
type Signs<const W: usize> = [[[f64; W]; W]; 3];

/// The rows within `W / 2` of row `(j, k)` of every component, and their signs: periodic
/// wraps along y and z, reflections across a mirror plane along y.
#[inline(always)]
fn neighbour_rows<const DIM: usize, const W: usize>(
    n: [usize; 3],
    u: &[Vec<f64>],
    j: usize,
    k: usize,
    mirror: [bool; 3],
) -> ([[[&[f64]; W]; W]; 3], Signs<W>) {
    let [nx, ny, nz] = n;
    let reach = (W / 2) as i64;
    let mut signs = [[[1.0; W]; W]; 3];
    let rows = std::array::from_fn(|comp| {
        std::array::from_fn(|oy| {
            std::array::from_fn(|oz| {
                let (jj, sy) = image(j as i64 + oy as i64 - reach, ny, mirror[1], comp == 1);
                let kk = if DIM == 3 {
                    image(k as i64 + oz as i64 - reach, nz, false, false).0
                } else {
                    k
                };
                signs[comp][oy][oz] = sy;
                let b = nx * (jj + ny * kk);
                &u[if comp < DIM { comp } else { 0 }][b..b + nx]
            })
        })
    });
    (rows, signs)
}

/// The outputs of a sweep over a run of z planes: the force, `N(u^n)` and rhs arrays of
/// the three components, in that order (a component the grid lacks is empty).
pub(crate) type Outputs<'a> = PlaneSlices<'a, f64, 9>;

/// Writes `rhs` for every component, keeps `N(u^n)` in `prev` for the next step and zeroes
/// `force`. All components are done row by row in one pass, so each velocity row is read
/// from memory once for all of them.
pub(crate) fn sweep<const DIM: usize>(
    n: [usize; 3],
    u: &[Vec<f64>],
    out: Outputs<'_>,
    c: &RhsCoeffs,
) {
    let [nx, ny, _] = n;
    let (k0, planes) = (out.k0, out.planes);
    let [f0, f1, f2, p0, p1, p2, r0, r1, r2] = out.arrays;
    for k in k0..k0 + planes {
        for j in 0..ny {
            let base = nx * (j + ny * (k - k0));
            let (rows, signs) = neighbour_rows::<DIM, 3>(n, u, j, k, c.mirror);
            let range = base..base + nx;
            row::<DIM, 0>(
                &rows,
                &signs,
                nx,
                &mut f0[range.clone()],
                &mut p0[range.clone()],
                &mut r0[range.clone()],
                c,
            );
            row::<DIM, 1>(
                &rows,
                &signs,
                nx,
                &mut f1[range.clone()],
                &mut p1[range.clone()],
                &mut r1[range.clone()],
                c,
            );
            if DIM == 3 {
                row::<DIM, 2>(
                    &rows,
                    &signs,
                    nx,
                    &mut f2[range.clone()],
                    &mut p2[range.clone()],
                    &mut r2[range],
                    c,
                );
            }
        }
    }
}

/// One grid row of component `D`.
#[inline(always)]
fn row<const DIM: usize, const D: usize>(
    rows: &Rows<'_>,
    signs: &Signs<3>,
    nx: usize,
    f: &mut [f64],
    p: &mut [f64],
    r: &mut [f64],
    c: &RhsCoeffs,
) {
    let (f, p, r) = (&mut f[..nx], &mut p[..nx], &mut r[..nx]);
    let rows: Rows<'_> = rows.map(|a| a.map(|b| b.map(|s| &s[..nx])));
    let rows = &rows;
    let finish = |f: &mut [f64],
                  p: &mut [f64],
                  r: &mut [f64],
                  i: usize,
                  (uc, lap, conv): (f64, f64, f64)| {
        let n_half = c.w_now * conv + c.w_prev * p[i];
        p[i] = conv;
        r[i] = uc + c.dt_rho * (f[i] - c.rho * n_half) + c.half_nu_dt * lap;
        f[i] = 0.0;
    };
    // The two seam points: their x neighbours (index and sign per lattice) found once.
    for i in [0, nx - 1] {
        let side = |odd: bool| -> [(usize, f64); 3] {
            std::array::from_fn(|o| image(i as i64 + o as i64 - 1, nx, c.mirror[0], odd))
        };
        let xs = [side(true), side(false)];
        let v = point::<DIM, D, f64>(
            |comp, ox, oy, oz| {
                let (x, sx) = xs[usize::from(comp != 0)][(ox + 1) as usize];
                let (oy, oz) = ((oy + 1) as usize, (oz + 1) as usize);
                sx * signs[comp][oy][oz] * rows[comp][oy][oz][x]
            },
            c,
        );
        finish(f, p, r, i, v);
    }
    let signed = is_reflected(signs);
    let sign =
        |comp: usize, oy: isize, oz: isize| signs[comp][(oy + 1) as usize][(oz + 1) as usize];
    let row_at =
        |comp: usize, oy: isize, oz: isize| rows[comp][(oy + 1) as usize][(oz + 1) as usize];
    // The interior four points at a time; the rest one at a time.
    let mut i = 1;
    while i + 4 < nx {
        let v = point::<DIM, D, F4>(
            |comp, ox, oy, oz| {
                let row = row_at(comp, oy, oz);
                // SAFETY: 1 ≤ i and i + 4 ≤ nx − 1 with |ox| ≤ 1, and every row holds nx
                // values: the four values i + ox … i + ox + 3 are in the row.
                let v = F4(unsafe {
                    std::ptr::read_unaligned(
                        row.as_ptr().add(i.wrapping_add_signed(ox)) as *const [f64; 4]
                    )
                });
                if signed {
                    F4::splat(sign(comp, oy, oz)) * v
                } else {
                    v
                }
            },
            c,
        );
        let (uc, lap, conv) = (v.0 .0, v.1 .0, v.2 .0);
        for l in 0..4 {
            finish(f, p, r, i + l, (uc[l], lap[l], conv[l]));
        }
        i += 4;
    }
    for i in i..nx - 1 {
        let v = point::<DIM, D, f64>(
            |comp, ox, oy, oz| {
                let row = row_at(comp, oy, oz);
                // SAFETY: 1 ≤ i ≤ nx − 2 and |ox| ≤ 1, and every row holds nx values.
                let v = unsafe { *row.get_unchecked(i.wrapping_add_signed(ox)) };
                if signed {
                    sign(comp, oy, oz) * v
                } else {
                    v
                }
            },
            c,
        );
        finish(f, p, r, i, v);
    }
}

/// Whether any neighbour row is a signed reflection (only rows next to a mirror plane).
#[inline(always)]
fn is_reflected<const W: usize>(signs: &Signs<W>) -> bool {
    signs.iter().flatten().flatten().any(|&s| s != 1.0)
}

/// CUI (cubic upwind interpolation) value at a face, from the upwind point `u`, the point
/// `uu` upwind of it and the downwind point `d`. In the normalised variable
/// `φ̂ = (u − uu)/(d − uu)` the face value `φ̂_f` is
///
/// ```text
/// 3 φ̂                 0    < φ̂ ≤ 2/13
/// (5/6) φ̂ + 1/3       2/13 < φ̂ ≤ 4/5    i.e. φ_f = (2 d + 5 u − uu)/6
/// 1                   4/5  < φ̂ ≤ 1      i.e. φ_f = d
/// φ̂                   otherwise        i.e. φ_f = u (first-order upwind)
/// ```
///
/// The middle branch is the third-order upwind-biased (κ = 1/3) reconstruction: exact for
/// the cell averages of a quadratic, and a second-order value (error `−h² q''/24`) when
/// the data are point values, as MAC velocities are; the others keep the face value bounded by its neighbours (the
/// convection boundedness criterion), so that no new extrema are made. At extrema and
/// steep fronts the face value drops to first order. This is IBAMR's `CUI` limiter.
#[inline(always)]
pub(crate) fn cui(uu: f64, u: f64, d: f64) -> f64 {
    let den = d - uu;
    if den == 0.0 {
        return u;
    }
    let t = (u - uu) / den;
    if t > 0.0 && t <= 2.0 / 13.0 {
        uu + 3.0 * (u - uu)
    } else if t > 2.0 / 13.0 && t <= 0.8 {
        (2.0 * d + 5.0 * u - uu) * (1.0 / 6.0)
    } else if t > 0.8 && t <= 1.0 {
        d
    } else {
        u
    }
}

/// Flux `adv · φ_f` through the face between points 0 and 1 of `q = [q(−1), q(0), q(1),
/// q(2)]`, `φ_f` the CUI value from the side `adv` comes from.
#[inline(always)]
fn face_flux(adv: f64, qm1: f64, q0: f64, q1: f64, q2: f64) -> f64 {
    let phi = if adv >= 0.0 {
        cui(qm1, q0, q1)
    } else {
        cui(q2, q1, q0)
    };
    adv * phi
}

/// Laplacian and upwinded (CUI) convection term at one point, through
/// `g(component, ox, oy, oz)` with offsets up to ±2.
#[inline(always)]
fn point_cui<const DIM: usize, const D: usize>(
    g: impl Fn(usize, isize, isize, isize) -> f64,
    c: &RhsCoeffs,
) -> (f64, f64, f64) {
    let e = |a: usize, m: isize| -> [isize; 3] {
        let mut v = [0isize; 3];
        v[a] = m;
        v
    };
    let at = |comp: usize, o: [isize; 3]| g(comp, o[0], o[1], o[2]);
    let zero = [0isize; 3];
    let uc = at(D, zero);
    let mut lap = 0.0;
    let mut conv = 0.0;
    for a in 0..DIM {
        let q = |m: isize| at(D, e(a, m));
        let (qm1, q1) = (q(-1), q(1));
        lap += (q1 - 2.0 * uc + qm1) * c.inv_h2[a];
        if c.convection {
            let (qm2, q2) = (q(-2), q(2));
            let (adv_hi, adv_lo) = if a == D {
                (0.5 * (uc + q1), 0.5 * (uc + qm1))
            } else {
                let mut hi_lo = e(a, 1);
                hi_lo[D] = -1;
                (
                    0.5 * (at(a, e(a, 1)) + at(a, hi_lo)),
                    0.5 * (at(a, zero) + at(a, e(D, -1))),
                )
            };
            let hi = face_flux(adv_hi, qm1, uc, q1, q2);
            let lo = face_flux(adv_lo, qm2, qm1, uc, q1);
            conv += (hi - lo) * c.inv_h[a];
        }
    }
    (uc, lap, conv)
}

/// The velocity rows within two of one grid row: `rows[component][oy + 2][oz + 2]`.
type Rows5<'a> = [[[&'a [f64]; 5]; 5]; 3];

/// [`sweep`] with the upwinded (CUI) convection term.
pub(crate) fn sweep_cui<const DIM: usize>(
    n: [usize; 3],
    u: &[Vec<f64>],
    out: Outputs<'_>,
    c: &RhsCoeffs,
) {
    let [nx, ny, _] = n;
    let (k0, planes) = (out.k0, out.planes);
    let [f0, f1, f2, p0, p1, p2, r0, r1, r2] = out.arrays;
    for k in k0..k0 + planes {
        for j in 0..ny {
            let base = nx * (j + ny * (k - k0));
            let (rows, signs) = neighbour_rows::<DIM, 5>(n, u, j, k, c.mirror);
            let range = base..base + nx;
            row_cui::<DIM, 0>(
                &rows,
                &signs,
                nx,
                &mut f0[range.clone()],
                &mut p0[range.clone()],
                &mut r0[range.clone()],
                c,
            );
            row_cui::<DIM, 1>(
                &rows,
                &signs,
                nx,
                &mut f1[range.clone()],
                &mut p1[range.clone()],
                &mut r1[range.clone()],
                c,
            );
            if DIM == 3 {
                row_cui::<DIM, 2>(
                    &rows,
                    &signs,
                    nx,
                    &mut f2[range.clone()],
                    &mut p2[range.clone()],
                    &mut r2[range],
                    c,
                );
            }
        }
    }
}

/// One grid row of component `D`, upwinded convection.
#[inline(always)]
fn row_cui<const DIM: usize, const D: usize>(
    rows: &Rows5<'_>,
    signs: &Signs<5>,
    nx: usize,
    f: &mut [f64],
    p: &mut [f64],
    r: &mut [f64],
    c: &RhsCoeffs,
) {
    let mut finish = |i: usize, (uc, lap, conv): (f64, f64, f64)| {
        let n_half = c.w_now * conv + c.w_prev * p[i];
        p[i] = conv;
        r[i] = uc + c.dt_rho * (f[i] - c.rho * n_half) + c.half_nu_dt * lap;
        f[i] = 0.0;
    };
    // Two seam points at each end wrap; each point is visited once on any row length.
    let lo = nx.min(2);
    let hi = nx.saturating_sub(2).max(lo);
    for i in (0..lo).chain(hi..nx) {
        let v = point_cui::<DIM, D>(
            |comp, ox, oy, oz| {
                let (x, sx) = image(i as i64 + ox as i64, nx, c.mirror[0], comp == 0);
                let (oy, oz) = ((oy + 2) as usize, (oz + 2) as usize);
                sx * signs[comp][oy][oz] * rows[comp][oy][oz][x]
            },
            c,
        );
        finish(i, v);
    }
    if is_reflected(signs) {
        for i in lo..hi {
            let v = point_cui::<DIM, D>(
                |comp, ox, oy, oz| {
                    let (oy, oz) = ((oy + 2) as usize, (oz + 2) as usize);
                    signs[comp][oy][oz] * rows[comp][oy][oz][(i as isize + ox) as usize]
                },
                c,
            );
            finish(i, v);
        }
        return;
    }
    for i in lo..hi {
        let v = point_cui::<DIM, D>(
            |comp, ox, oy, oz| {
                rows[comp][(oy + 2) as usize][(oz + 2) as usize][(i as isize + ox) as usize]
            },
            c,
        );
        finish(i, v);
    }
}

#[cfg(test)]
mod tests {
    use super::cui;

    #[test]
    fn cui_is_the_cubic_upwind_value_on_smooth_monotone_data() {
        // φ̂ = 0.5: the middle branch, (2 d + 5 u − uu)/6.
        assert_eq!(cui(0.0, 1.0, 2.0), (4.0 + 5.0) / 6.0);
        // Third order in the finite-volume sense: given the cell averages of a monotone
        // quadratic (cells of width 1 centred on 1, 2, 3) it returns the exact face value.
        let avg = |x: f64| x * x + 1.0 / 12.0;
        let q = |x: f64| x * x;
        let f = cui(avg(1.0), avg(2.0), avg(3.0));
        assert!((f - q(2.5)).abs() < 1e-14, "{f}");
    }

    #[test]
    fn cui_is_bounded_and_upwind_at_extrema() {
        // Extremum at the upwind point: first-order upwind.
        assert_eq!(cui(0.0, 1.0, 0.5), 1.0);
        // Flat: the upwind value.
        assert_eq!(cui(1.0, 1.0, 1.0), 1.0);
        // Steep front ahead (φ̂ near 1): the downwind value, never beyond it.
        assert_eq!(cui(0.0, 0.95, 1.0), 1.0);
        // Steep front behind (small φ̂): 3 φ̂, below the cubic's value.
        let f = cui(0.0, 0.1, 1.0);
        assert!((f - 0.3).abs() < 1e-15, "{f}");
        for &(uu, u, d) in &[(0.0, 0.3, 1.0), (2.0, 1.0, -1.0), (-1.0, -0.9, 0.0)] {
            let f = cui(uu, u, d);
            assert!(f >= u.min(d) && f <= u.max(d), "{uu} {u} {d} -> {f}");
        }
    }
}
