//! Equal-weight quadrature on a simplex by uniform ("red") refinement: level `k` splits
//! a triangle into `4^k` (a tetrahedron, by Bey's rule, into `8^k`) children of equal
//! volume and takes their centroids. The points of level `k` are `2^k` per edge, so a cell
//! whose longest edge is `l` gets points about `l / 2^k` apart; the body picks `k` per cell
//! and per step from the *current* edge lengths, as IBAMR's adaptive rule does.
//!
//! The rule is exact for linear integrands (the centroid rule is, on every child), and its
//! points are affine images of one barycentric table per level.

/// Barycentric coordinates (stride `D + 1`) of the points of each level `0..=max_level`.
#[derive(Clone, Debug)]
pub struct Rules {
    dim: usize,
    levels: Vec<Vec<f64>>,
}

fn midpoint(a: &[f64], b: &[f64]) -> Vec<f64> {
    a.iter().zip(b).map(|(x, y)| 0.5 * (x + y)).collect()
}

fn refine(simplex: &[Vec<f64>]) -> Vec<Vec<Vec<f64>>> {
    let m = |i: usize, j: usize| midpoint(&simplex[i], &simplex[j]);
    match simplex.len() {
        2 => vec![
            vec![simplex[0].clone(), m(0, 1)],
            vec![m(0, 1), simplex[1].clone()],
        ],
        3 => {
            let (a, b, c) = (&simplex[0], &simplex[1], &simplex[2]);
            let (ab, bc, ca) = (m(0, 1), m(1, 2), m(2, 0));
            vec![
                vec![a.clone(), ab.clone(), ca.clone()],
                vec![ab.clone(), b.clone(), bc.clone()],
                vec![ca.clone(), bc.clone(), c.clone()],
                vec![ab, bc, ca],
            ]
        }
        4 => {
            let x = |i: usize| simplex[i].clone();
            let (x01, x02, x03, x12, x13, x23) =
                (m(0, 1), m(0, 2), m(0, 3), m(1, 2), m(1, 3), m(2, 3));
            vec![
                vec![x(0), x01.clone(), x02.clone(), x03.clone()],
                vec![x01.clone(), x(1), x12.clone(), x13.clone()],
                vec![x02.clone(), x12.clone(), x(2), x23.clone()],
                vec![x03.clone(), x13.clone(), x23.clone(), x(3)],
                vec![x01.clone(), x02.clone(), x03.clone(), x13.clone()],
                vec![x01.clone(), x02.clone(), x12.clone(), x13.clone()],
                vec![x02.clone(), x03.clone(), x13.clone(), x23.clone()],
                vec![x02, x12, x13, x23],
            ]
        }
        n => unreachable!("simplices of 2 to 4 vertices, not {n}"),
    }
}

impl Rules {
    /// The rules for dimension `dim` (1, 2 or 3) up to `max_level`.
    pub fn new(dim: usize, max_level: usize) -> Rules {
        let k = dim + 1;
        let corner: Vec<Vec<f64>> = (0..k)
            .map(|i| (0..k).map(|j| if i == j { 1.0 } else { 0.0 }).collect())
            .collect();
        let mut simplices = vec![corner];
        let mut levels = Vec::new();
        for level in 0..=max_level {
            if level > 0 {
                simplices = simplices.iter().flat_map(|s| refine(s)).collect();
            }
            let mut pts = Vec::with_capacity(simplices.len() * k);
            for s in &simplices {
                for j in 0..k {
                    pts.push(s.iter().map(|v| v[j]).sum::<f64>() / k as f64);
                }
            }
            levels.push(pts);
        }
        Rules { dim, levels }
    }

    /// The deepest level.
    pub fn max_level(&self) -> usize {
        self.levels.len() - 1
    }

    /// Barycentric coordinates of level `level`, stride `dim + 1`.
    #[inline]
    pub fn points(&self, level: usize) -> &[f64] {
        &self.levels[level.min(self.max_level())]
    }

    /// Number of points of a level.
    #[inline]
    pub fn count(&self, level: usize) -> usize {
        self.points(level).len() / (self.dim + 1)
    }

    /// The level whose points are at most `spacing` apart on a cell of longest edge `edge`.
    #[inline]
    pub fn level_for(&self, edge: f64, spacing: f64) -> usize {
        let mut level = 0;
        let mut l = edge;
        while l > spacing && level < self.max_level() {
            l *= 0.5;
            level += 1;
        }
        level
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rules_integrate_linear_functions_exactly_with_equal_weights() {
        for dim in [1, 2, 3] {
            let r = Rules::new(dim, 3);
            for level in 0..=3 {
                let p = r.points(level);
                let n = r.count(level);
                assert_eq!(n, (1usize << (dim * level)));
                // The mean of each barycentric coordinate is 1/(dim+1): ∫ φ_j = V/(dim+1).
                for j in 0..=dim {
                    let mean: f64 = (0..n).map(|q| p[q * (dim + 1) + j]).sum::<f64>() / n as f64;
                    assert!((mean - 1.0 / (dim + 1) as f64).abs() < 1e-14);
                }
                // Coordinates of a point sum to one and lie inside.
                for q in 0..n {
                    let s: f64 = p[q * (dim + 1)..(q + 1) * (dim + 1)].iter().sum();
                    assert!((s - 1.0).abs() < 1e-14);
                    assert!(p[q * (dim + 1)..(q + 1) * (dim + 1)]
                        .iter()
                        .all(|&v| v > 0.0));
                }
            }
            assert_eq!(r.level_for(1.0, 0.3), 2);
            assert_eq!(r.level_for(0.2, 0.3), 0);
        }
    }
}
