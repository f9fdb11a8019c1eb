//! Small dense `D × D` matrices (D = 2 or 3) as arrays: what the finite-element laws need
//! (products, transpose, determinant, inverse), without a generic linear-algebra crate's
//! trait bounds in every signature.

/// A `D × D` matrix, row-major: `m[i][j]` is row `i`, column `j`.
pub type Mat<const D: usize> = [[f64; D]; D];

/// The identity.
pub fn identity<const D: usize>() -> Mat<D> {
    std::array::from_fn(|i| std::array::from_fn(|j| if i == j { 1.0 } else { 0.0 }))
}

/// `a b`.
pub fn mul<const D: usize>(a: &Mat<D>, b: &Mat<D>) -> Mat<D> {
    std::array::from_fn(|i| std::array::from_fn(|j| (0..D).map(|k| a[i][k] * b[k][j]).sum()))
}

/// `aᵀ`.
pub fn transpose<const D: usize>(a: &Mat<D>) -> Mat<D> {
    std::array::from_fn(|i| std::array::from_fn(|j| a[j][i]))
}

/// `a v`.
pub fn mul_vec<const D: usize>(a: &Mat<D>, v: &[f64; D]) -> [f64; D] {
    std::array::from_fn(|i| (0..D).map(|k| a[i][k] * v[k]).sum())
}

/// `a : b`.
pub fn ddot<const D: usize>(a: &Mat<D>, b: &Mat<D>) -> f64 {
    (0..D)
        .map(|i| (0..D).map(|j| a[i][j] * b[i][j]).sum::<f64>())
        .sum()
}

/// `det a`.
pub fn det<const D: usize>(a: &Mat<D>) -> f64 {
    match D {
        1 => a[0][0],
        2 => a[0][0] * a[1][1] - a[0][1] * a[1][0],
        3 => {
            a[0][0] * (a[1][1] * a[2][2] - a[1][2] * a[2][1])
                - a[0][1] * (a[1][0] * a[2][2] - a[1][2] * a[2][0])
                + a[0][2] * (a[1][0] * a[2][1] - a[1][1] * a[2][0])
        }
        _ => unimplemented!("matrices of dimension 1 to 3"),
    }
}

/// `a⁻ᵀ = cof(a) / det a` (the cofactor matrix needs no transpose), or None if singular.
pub fn inverse_transpose<const D: usize>(a: &Mat<D>) -> Option<Mat<D>> {
    let d = det(a);
    if d == 0.0 || !d.is_finite() {
        return None;
    }
    let c: Mat<D> = match D {
        1 => std::array::from_fn(|_| std::array::from_fn(|_| 1.0)),
        2 => std::array::from_fn(|i| {
            std::array::from_fn(|j| {
                let s = if (i + j) % 2 == 0 { 1.0 } else { -1.0 };
                s * a[1 - i][1 - j]
            })
        }),
        3 => std::array::from_fn(|i| {
            std::array::from_fn(|j| {
                let (r0, r1) = ((i + 1) % 3, (i + 2) % 3);
                let (c0, c1) = ((j + 1) % 3, (j + 2) % 3);
                a[r0][c0] * a[r1][c1] - a[r0][c1] * a[r1][c0]
            })
        }),
        _ => unimplemented!("matrices of dimension 1 to 3"),
    };
    Some(std::array::from_fn(|i| {
        std::array::from_fn(|j| c[i][j] / d)
    }))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn inverse_transpose_inverts() {
        let a: Mat<3> = [[2.0, 0.3, -0.1], [0.2, 1.5, 0.4], [-0.3, 0.1, 0.9]];
        let it = inverse_transpose(&a).unwrap();
        let p = mul(&transpose(&it), &a);
        for (i, row) in p.iter().enumerate() {
            for (j, v) in row.iter().enumerate() {
                assert!((v - if i == j { 1.0 } else { 0.0 }).abs() < 1e-14);
            }
        }
        let b: Mat<2> = [[1.2, 0.4], [-0.3, 0.8]];
        let p = mul(&transpose(&inverse_transpose(&b).unwrap()), &b);
        assert!((p[0][0] - 1.0).abs() < 1e-15 && p[0][1].abs() < 1e-15);
        assert!((det(&b) - (0.96 + 0.12)).abs() < 1e-15);
    }
}
