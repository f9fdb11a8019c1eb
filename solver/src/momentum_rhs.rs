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
//! The sweep runs row by row (x fastest). Every point is computed by the same inlined
//! formula through an accessor; interior points address their x neighbours directly and
//! only the two seam points of each row wrap, which lets the compiler keep the inner loop
//! tight. Dimension and component are const parameters, so the neighbour offsets are
//! constants.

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
}

/// Laplacian and convection term at one point, through `g(component, ox, oy, oz)`.
#[inline(always)]
fn point<const DIM: usize, const D: usize>(
    g: impl Fn(usize, isize, isize, isize) -> f64,
    c: &RhsCoeffs,
) -> (f64, f64, f64) {
    let e = |a: usize| -> [isize; 3] {
        let mut v = [0isize; 3];
        v[a] = 1;
        v
    };
    let at = |comp: usize, o: [isize; 3]| g(comp, o[0], o[1], o[2]);
    let sub = |a: [isize; 3], b: [isize; 3]| [a[0] - b[0], a[1] - b[1], a[2] - b[2]];
    let neg = |a: [isize; 3]| [-a[0], -a[1], -a[2]];
    let zero = [0isize; 3];
    let uc = at(D, zero);
    let mut lap = 0.0;
    for a in 0..DIM {
        lap += (at(D, e(a)) - 2.0 * uc + at(D, neg(e(a)))) * c.inv_h2[a];
    }
    let mut conv = 0.0;
    if c.convection {
        let ed = e(D);
        let up = 0.5 * (uc + at(D, ed));
        let um = 0.5 * (uc + at(D, neg(ed)));
        conv += (up * up - um * um) * c.inv_h[D];
        for a in 0..DIM {
            if a == D {
                continue;
            }
            let ea = e(a);
            let hi = 0.25 * (at(D, ea) + uc) * (at(a, ea) + at(a, sub(ea, ed)));
            let lo = 0.25 * (uc + at(D, neg(ea))) * (at(a, zero) + at(a, neg(ed)));
            conv += (hi - lo) * c.inv_h[a];
        }
    }
    (uc, lap, conv)
}

/// The velocity rows around one grid row: `rows[component][oy + 1][oz + 1]`. In 2D the
/// third component repeats the first and the z offsets repeat the row; neither is read.
type Rows<'a> = [[[&'a [f64]; 3]; 3]; 3];

/// Per-component outputs of the sweep.
pub(crate) struct Outputs<'a> {
    pub force: &'a mut [Vec<f64>],
    pub prev: &'a mut [Vec<f64>],
    pub rhs: &'a mut [Vec<f64>],
}

/// Writes `rhs` for every component, keeps `N(u^n)` in `prev` for the next step and zeroes
/// `force`. All components are done row by row in one pass, so each velocity row is read
/// from memory once for all of them.
pub(crate) fn sweep<const DIM: usize>(
    n: [usize; 3],
    u: &[Vec<f64>],
    mut out: Outputs<'_>,
    c: &RhsCoeffs,
) {
    let [nx, ny, nz] = n;
    let wrap =
        |m: usize, by: isize, len: usize| (m as isize + by).rem_euclid(len as isize) as usize;
    for k in 0..nz {
        for j in 0..ny {
            let base = nx * (j + ny * k);
            let rows: Rows<'_> = std::array::from_fn(|comp| {
                std::array::from_fn(|oy| {
                    std::array::from_fn(|oz| {
                        let jj = wrap(j, oy as isize - 1, ny);
                        let kk = if DIM == 3 {
                            wrap(k, oz as isize - 1, nz)
                        } else {
                            k
                        };
                        let b = nx * (jj + ny * kk);
                        &u[if comp < DIM { comp } else { 0 }][b..b + nx]
                    })
                })
            });
            let range = base..base + nx;
            let o = &mut out;
            row::<DIM, 0>(
                &rows,
                nx,
                &mut o.force[0][range.clone()],
                &mut o.prev[0][range.clone()],
                &mut o.rhs[0][range.clone()],
                c,
            );
            row::<DIM, 1>(
                &rows,
                nx,
                &mut o.force[1][range.clone()],
                &mut o.prev[1][range.clone()],
                &mut o.rhs[1][range.clone()],
                c,
            );
            if DIM == 3 {
                row::<DIM, 2>(
                    &rows,
                    nx,
                    &mut o.force[2][range.clone()],
                    &mut o.prev[2][range.clone()],
                    &mut o.rhs[2][range],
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
    for i in [0, nx - 1] {
        let v = point::<DIM, D>(
            |comp, ox, oy, oz| {
                let x = (i as isize + ox).rem_euclid(nx as isize) as usize;
                rows[comp][(oy + 1) as usize][(oz + 1) as usize][x]
            },
            c,
        );
        finish(i, v);
    }
    for i in 1..nx - 1 {
        let v = point::<DIM, D>(
            |comp, ox, oy, oz| {
                rows[comp][(oy + 1) as usize][(oz + 1) as usize][(i as isize + ox) as usize]
            },
            c,
        );
        finish(i, v);
    }
}
