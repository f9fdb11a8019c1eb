//! What makes the 3D marker loops vectorise: a marker's six 1D stencils computed side by
//! side in lanes, and whether the processor has AVX2 to run the loops compiled for it.

use super::lattice::Lattice;
use crate::coupling::delta::{bspline2_weights, bspline3_weights};

/// Whether the processor has AVX2: the marker loops then run compiled for it, and the
/// 4-wide stencil rows take one register instead of two. The operations are the same IEEE
/// ones (no fused multiply–add is formed), so the results are the same bits on either path.
#[inline(always)]
pub(super) fn has_avx2() -> bool {
    #[cfg(target_arch = "x86_64")]
    {
        std::arch::is_x86_feature_detected!("avx2")
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        false
    }
}

/// The six 1D stencils of a 3D marker (two lattices × three axes) side by side in
/// lanes `l = 3 · lattice + axis` (lanes 6 and 7 are padding): the floor `m[l]` of the
/// marker's lattice coordinate and the four weights `w[b][l]`, computed lane by lane so
/// that the roots and weights vectorise. The arithmetic is [`stencil`]'s, with
/// `x · (1/h)` for `x / h` (the 2D path keeps the division, and with it the fibre runs'
/// bits).
///
/// [`stencil`]: crate::coupling::delta::stencil
#[inline(always)]
#[allow(clippy::needless_range_loop)] // lanes index several arrays alike
pub(super) fn lanes_3d(lat: &Lattice, x: &[f64; 3]) -> ([f64; 8], [[f64; 8]; 4]) {
    let mut g = [0.0f64; 8];
    for a in 0..3 {
        g[a] = x[a] * lat.inv_h[a];
        g[a + 3] = g[a] - 0.5;
    }
    let mut m = [0.0f64; 8];
    let mut w = [[0.0f64; 8]; 4];
    if lat.bspline {
        // Faces along the component's own axis take the cubic, centres the quadratic
        // ([`MarkerStencil::lattice`]): lanes 0–2 are the face lattices, 3–5 the centres.
        for l in 0..6 {
            m[l] = g[l].floor();
            let t = g[l] - m[l];
            let wl = if l < 3 {
                bspline3_weights(t)
            } else {
                bspline2_weights(t)
            };
            for b in 0..4 {
                w[b][l] = wl[b];
            }
        }
        return (m, w);
    }
    for l in 0..8 {
        // `floor` is one vector instruction where the loops are compiled for AVX2 (which
        // implies SSE4.1's rounding); a truncation through an integer, as the baseline
        // target would need, has saturating conversions that stay scalar.
        m[l] = g[l].floor();
        let t = g[l] - m[l];
        let q = (1.0 + 4.0 * t - 4.0 * t * t).sqrt();
        w[0][l] = (3.0 - 2.0 * t - q) * 0.125;
        w[1][l] = (3.0 - 2.0 * t + q) * 0.125;
        w[2][l] = (1.0 + 2.0 * t + q) * 0.125;
        w[3][l] = (1.0 + 2.0 * t - q) * 0.125;
    }
    (m, w)
}
