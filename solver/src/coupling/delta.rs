//! Peskin's four-point regularised delta function (seed eq. 2.2.18).
//!
//! The seed prints the outer branch as `(5 − 2|r| + √(−7 + 12|r| − 4r²))/8`; the sign of
//! the root must be minus (Peskin 2002, eq. 6.27): with a plus sign φ(1) would be 1/2 from
//! outside and 1/4 from inside, and the weights would not sum to one. See
//! `docs/model-notes.md`.

/// Which kernel a grid spreads and interpolates with. It is named by the grid (the
/// kernel's support sets what a grid can hold), so it is defined there.
pub use crate::fluid::grid::Kernel;

/// The cubic B-spline's weights at the lattice points `m − 1 … m + 2` of a point at
/// `m + t`, `t ∈ [0, 1)`.
#[inline(always)]
pub fn bspline3_weights(t: f64) -> [f64; 4] {
    let s = 1.0 - t;
    let t2 = t * t;
    let t3 = t2 * t;
    [
        s * s * s / 6.0,
        (3.0 * t3 - 6.0 * t2 + 4.0) / 6.0,
        (-3.0 * t3 + 3.0 * t2 + 3.0 * t + 1.0) / 6.0,
        t3 / 6.0,
    ]
}

/// The quadratic B-spline's weights (support 3) at the lattice points `m − 1 … m + 2` of a
/// point at `m + t`, `t ∈ [0, 1)`: one of the end weights is zero.
#[inline(always)]
pub fn bspline2_weights(t: f64) -> [f64; 4] {
    if t < 0.5 {
        let a = 0.5 - t;
        let b = 0.5 + t;
        [0.5 * a * a, 0.75 - t * t, 0.5 * b * b, 0.0]
    } else {
        let a = 1.5 - t;
        let b = t - 0.5;
        [0.0, 0.5 * a * a, 0.75 - (1.0 - t) * (1.0 - t), 0.5 * b * b]
    }
}

/// The 1D kernel `φ(r)`, supported on `|r| < 2`.
pub fn phi(r: f64) -> f64 {
    let r = r.abs();
    if r < 1.0 {
        (3.0 - 2.0 * r + (1.0 + 4.0 * r - 4.0 * r * r).sqrt()) / 8.0
    } else if r < 2.0 {
        (5.0 - 2.0 * r - (-7.0 + 12.0 * r - 4.0 * r * r).sqrt()) / 8.0
    } else {
        0.0
    }
}

/// The four lattice points within reach of `x` (in grid units: lattice points at the
/// integers) and their weights, with one square root. Returns `(m, w)` such that the
/// weight of lattice point `m + a − 1` is `w[a]`.
#[inline(always)]
pub fn stencil(x: f64) -> (i64, [f64; 4]) {
    let m = floor(x);
    let t = x - m;
    // All four branches share the same root: 1 + 4t − 4t² = −7 + 12(1+t) − 4(1+t)² = …
    let q = (1.0 + 4.0 * t - 4.0 * t * t).sqrt();
    let w = [
        (3.0 - 2.0 * t - q) * 0.125,
        (3.0 - 2.0 * t + q) * 0.125,
        (1.0 + 2.0 * t + q) * 0.125,
        (1.0 + 2.0 * t - q) * 0.125,
    ];
    (m as i64, w)
}

/// `x.floor()` without the libm call that the baseline x86-64 target makes of it (the
/// rounding instruction needs SSE4.1): a truncation, corrected below zero. The same value
/// as `f64::floor` for every `|x| < 2⁶³`; markers lie within a few cells of the grid.
#[inline(always)]
fn floor(x: f64) -> f64 {
    let t = x as i64 as f64;
    if t > x {
        t - 1.0
    } else {
        t
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn stencil_matches_phi_and_moments() {
        for s in 0..50 {
            let x = -3.7 + s as f64 * 0.173;
            let (m, w) = stencil(x);
            let mut sum = 0.0;
            let mut first = 0.0;
            let mut sq = 0.0;
            for (a, wa) in w.iter().enumerate() {
                let node = (m + a as i64 - 1) as f64;
                assert!((wa - phi(x - node)).abs() < 1e-15);
                sum += wa;
                first += wa * (node - x);
                sq += wa * wa;
            }
            // Peskin's conditions: unit sum, zero first moment, sum of squares 3/8.
            assert!((sum - 1.0).abs() < 1e-15);
            assert!(first.abs() < 1e-14);
            assert!((sq - 0.375).abs() < 1e-14);
        }
    }

    #[test]
    fn fast_floor_is_floor() {
        // −0.0 floors to +0.0 here: t = x − m is then −0.0, which gives the same weights.
        for x in [
            -3.5,
            -3.0,
            -2.999_999_999_999_999_6,
            -0.0,
            0.0,
            1e-300,
            -1e-300,
            0.5,
            7.0,
            1e15 + 0.5,
        ] {
            assert_eq!(floor(x), x.floor());
        }
    }

    #[test]
    fn the_bspline_weights_are_a_partition_of_unity_and_the_cubics_slope_is_the_quadratics_difference(
    ) {
        // The weight of lattice point 0 for a point at r: index 0 = m + a − 1.
        let at_origin = |weights: fn(f64) -> [f64; 4], r: f64| {
            let m = r.floor();
            let a = -(m as i64) + 1;
            if (0..4).contains(&a) {
                weights(r - m)[a as usize]
            } else {
                0.0
            }
        };
        let cubic = |r: f64| at_origin(bspline3_weights, r);
        let quad = |r: f64| at_origin(bspline2_weights, r);
        for s in 0..200 {
            let t = s as f64 / 200.0;
            let (c, q) = (bspline3_weights(t), bspline2_weights(t));
            assert!((c.iter().sum::<f64>() - 1.0).abs() < 1e-15);
            assert!((q.iter().sum::<f64>() - 1.0).abs() < 1e-15);
            // Zero first moment: both are symmetric about the point.
            let m1: f64 = (0..4).map(|a| c[a] * (a as f64 - 1.0 - t)).sum();
            let m2: f64 = (0..4).map(|a| q[a] * (a as f64 - 1.0 - t)).sum();
            assert!(m1.abs() < 1e-14 && m2.abs() < 1e-14, "{t}: {m1} {m2}");
            // d/dr B3(r) = B2(r + 1/2) − B2(r − 1/2), by central differences.
            let r = -2.3 + 4.6 * t;
            let e = 1e-6;
            let slope = (cubic(r + e) - cubic(r - e)) / (2.0 * e);
            let diff = quad(r + 0.5) - quad(r - 0.5);
            assert!((slope - diff).abs() < 1e-8, "{r}: {slope} vs {diff}");
        }
        // Continuous where the quadratic changes branch.
        let (a, b) = (bspline2_weights(0.5 - 1e-13), bspline2_weights(0.5));
        for k in 0..4 {
            assert!((a[k] - b[k]).abs() < 1e-12);
        }
    }

    #[test]
    fn continuous_at_branch_points() {
        for r in [1.0f64, 2.0] {
            assert!((phi(r - 1e-12) - phi(r + 1e-12)).abs() < 1e-6);
        }
        assert_eq!(phi(2.0), 0.0);
        assert!((phi(0.0) - 0.5).abs() < 1e-15);
    }
}
