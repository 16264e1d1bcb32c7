//! Floating-point filters in front of the exact predicates: the sign of a determinant computed in
//! `f64`, returned only when a forward error bound proves it, and `None` otherwise (the caller then
//! asks Geogram's exact, symbolically perturbed predicate).
//!
//! **Why.** Geogram has the same filters, but each call crosses into C++ (no inlining) and logs
//! statistics; the triangulation makes about 40 predicate calls per inserted point, and on
//! non-degenerate input nearly all of them are decided by the filter. Inlined here they cost a few
//! nanoseconds each.
//!
//! **Error bounds** (Shewchuk 1997, "Adaptive precision floating-point arithmetic and fast robust
//! geometric predicates", Sect. 4; eps = 2^-53, the unit roundoff). A determinant evaluated by
//! cofactor expansion from rounded input differences is a sum of products of k rounded
//! differences; its computed value differs from the exact determinant of the input by at most
//! c eps P, where P (the *permanent*) is the same expansion evaluated with absolute values, and c
//! counts the roundings along one product-and-sum path plus second-order terms. Shewchuk derives
//! c = 7 + 56 eps for the 3x3 orientation and c = 16 + 224 eps for the 4x4 in-sphere test (whose
//! lifted column is itself a rounded sum of three squares, three roundings more than our column of
//! one rounded difference h_i - h_4). The bounds used below are larger still (8 eps and 18 eps),
//! and P is rounded upwards by the factor (1 + 8 eps). A filter answers only when |det| exceeds the
//! bound, so its answer is the sign of the exact determinant of the same `f64` inputs, which is
//! what the exact predicate would return (its symbolic perturbation only acts on an exact zero).
//! Underflow would void the bound: a permanent below 1e-200 is left to the exact predicate.

/// Unit roundoff of f64 \[-\].
const EPS: f64 = f64::EPSILON * 0.5;
/// Error-bound factor of the 3x3 orientation determinant \[-\].
const ORIENT_BOUND: f64 = 8.0 * EPS * (1.0 + 8.0 * EPS);
/// Error-bound factor of the 4x4 lifted determinant \[-\].
const LIFTED_BOUND: f64 = 18.0 * EPS * (1.0 + 8.0 * EPS);
/// Smallest permanent the bounds are trusted for (far above the subnormal range).
const TINY: f64 = 1e-200;

#[inline(always)]
fn sub(a: &[f64; 3], b: &[f64; 3]) -> [f64; 3] {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}

/// Sign of det[b - a, c - a, d - a] (Geogram's `orient_3d(a, b, c, d)`): +1, -1, or `None`
/// when the filter cannot decide (the points are coplanar or nearly so).
#[inline]
pub fn orient_3d(a: &[f64; 3], b: &[f64; 3], c: &[f64; 3], d: &[f64; 3]) -> Option<i16> {
    let u = sub(b, a);
    let v = sub(c, a);
    let w = sub(d, a);
    let m0 = v[1] * w[2] - v[2] * w[1];
    let m1 = v[2] * w[0] - v[0] * w[2];
    let m2 = v[0] * w[1] - v[1] * w[0];
    let det = u[0] * m0 + u[1] * m1 + u[2] * m2;
    let perm = u[0].abs() * ((v[1] * w[2]).abs() + (v[2] * w[1]).abs())
        + u[1].abs() * ((v[2] * w[0]).abs() + (v[0] * w[2]).abs())
        + u[2].abs() * ((v[0] * w[1]).abs() + (v[1] * w[0]).abs());
    decide(det, perm, ORIENT_BOUND)
}

/// The conflict test of a weighted point against a cell, with Geogram's `orient_3dlifted_SOS`
/// convention: +1 when the lifted point `p[4]` (x, y, z, h) lies below the hyperplane of the
/// lifted vertices p[0..4] (it is in conflict with the cell), -1 when above, whatever the
/// orientation of p0..p3; `None` when a determinant is too close to zero to decide (the exact
/// predicate then resolves it, with its symbolic perturbation for exact ties). `oriented` says
/// that the caller knows p0..p3 to be positively oriented (a cell of the triangulation being
/// built), which saves the orientation determinant.
///
/// It is sign(orient_3d(p0..p3)) times minus the sign of the 4x4 determinant whose rows are
/// (p_i - p4, h_i - h4), i = 0..3 (checked against Geogram in the tests).
#[inline]
pub fn conflict_lifted(p: [&[f64; 4]; 5], oriented: bool) -> Option<i16> {
    let o = if oriented {
        1
    } else {
        let xyz = |i: usize| [p[i][0], p[i][1], p[i][2]];
        orient_3d(&xyz(0), &xyz(1), &xyz(2), &xyz(3))?
    };
    let r: [[f64; 4]; 4] = std::array::from_fn(|i| std::array::from_fn(|k| p[i][k] - p[4][k]));
    // 2x2 minors of the x, y columns for the row pairs, then the 3x3 minors of the x, y, z columns
    // without row i, then the expansion along the h column.
    let xy = |i: usize, j: usize| r[i][0] * r[j][1] - r[j][0] * r[i][1];
    let axy = |i: usize, j: usize| (r[i][0] * r[j][1]).abs() + (r[j][0] * r[i][1]).abs();
    let m3 = |i: usize, j: usize, k: usize| r[i][2] * xy(j, k) - r[j][2] * xy(i, k) + r[k][2] * xy(i, j);
    let a3 = |i: usize, j: usize, k: usize| {
        r[i][2].abs() * axy(j, k) + r[j][2].abs() * axy(i, k) + r[k][2].abs() * axy(i, j)
    };
    let det = -r[0][3] * m3(1, 2, 3) + r[1][3] * m3(0, 2, 3) - r[2][3] * m3(0, 1, 3) + r[3][3] * m3(0, 1, 2);
    let perm = r[0][3].abs() * a3(1, 2, 3)
        + r[1][3].abs() * a3(0, 2, 3)
        + r[2][3].abs() * a3(0, 1, 3)
        + r[3][3].abs() * a3(0, 1, 2);
    let s = decide(det, perm, LIFTED_BOUND)?;
    Some(-o * s)
}

#[inline(always)]
fn decide(det: f64, perm: f64, bound: f64) -> Option<i16> {
    if !(perm >= TINY) {
        return None;
    }
    let err = bound * perm;
    if det > err {
        Some(1)
    } else if det < -err {
        Some(-1)
    } else {
        None
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use geogram_predicates as gp;
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    fn lift(p: &[f64; 3], w: f64) -> f64 {
        p[0] * p[0] + p[1] * p[1] + p[2] * p[2] - w
    }

    /// Every answer of the filters agrees with Geogram's exact predicates, on random points and on
    /// nearly degenerate ones (a point moved off a common plane or sphere by a few ulps), and the
    /// filters do decide the well-conditioned cases.
    #[test]
    fn filters_agree_with_the_exact_predicates() {
        super::super::regular::init_predicates();
        let mut rng = ChaCha8Rng::seed_from_u64(11);
        let (mut decided, mut total) = (0usize, 0usize);
        for trial in 0..200_000 {
            let scale = [1e-3, 1.0, 1e3][trial % 3];
            let mut p: [[f64; 3]; 5] = std::array::from_fn(|_| std::array::from_fn(|_| scale * rng.gen_range(-1.0..1.0)));
            let w: [f64; 5] = std::array::from_fn(|_| scale * scale * rng.gen_range(0.0..0.05));
            if trial % 4 == 1 {
                // p3 nearly in the plane of p0, p1, p2.
                let (s, t) = (rng.gen_range(-1.0..1.0), rng.gen_range(-1.0..1.0));
                p[3] = std::array::from_fn(|k| p[0][k] + s * (p[1][k] - p[0][k]) + t * (p[2][k] - p[0][k]));
                p[3][0] += p[3][0] * f64::EPSILON * rng.gen_range(-4.0..4.0);
            }
            let mut h: [f64; 5] = std::array::from_fn(|i| lift(&p[i], w[i]));
            if trial % 4 == 2 {
                // p4 nearly on the lifted hyperplane: a point of a lattice-like tie.
                h[4] = h[0] + (h[1] - h[0]) * 0.3;
                p[4] = std::array::from_fn(|k| p[0][k] + (p[1][k] - p[0][k]) * 0.3);
                h[4] += h[4].abs() * f64::EPSILON * rng.gen_range(-4.0..4.0);
            }
            let exact_o = gp::orient_3d(&p[0], &p[1], &p[2], &p[3]);
            if let Some(o) = orient_3d(&p[0], &p[1], &p[2], &p[3]) {
                assert_eq!(o, exact_o, "orient, trial {trial}: {p:?}");
            }
            if exact_o == 0 {
                continue;
            }
            let exact = gp::orient_3dlifted_SOS(&p[0], &p[1], &p[2], &p[3], &p[4], h[0], h[1], h[2], h[3], h[4]);
            let ph: [[f64; 4]; 5] = std::array::from_fn(|i| [p[i][0], p[i][1], p[i][2], h[i]]);
            let c = conflict_lifted([&ph[0], &ph[1], &ph[2], &ph[3], &ph[4]], false);
            if let Some(c) = c {
                assert_eq!(c, exact, "lifted, trial {trial}: {p:?} {h:?}");
            }
            if exact_o > 0 {
                if let Some(c) = conflict_lifted([&ph[0], &ph[1], &ph[2], &ph[3], &ph[4]], true) {
                    assert_eq!(c, exact, "lifted (oriented), trial {trial}: {p:?} {h:?}");
                }
            }
            if trial % 4 == 0 || trial % 4 == 3 {
                total += 1;
                decided += c.is_some() as usize;
            }
        }
        // Random (well-conditioned) cases are nearly all decided by the filter.
        assert!(decided as f64 > 0.99 * total as f64, "the filter decided only {decided} of {total}");
    }

    #[test]
    fn exact_ties_are_left_to_the_exact_predicate() {
        let a = [0.0, 0.0, 0.0];
        let b = [1.0, 0.0, 0.0];
        let c = [0.0, 1.0, 0.0];
        assert_eq!(orient_3d(&a, &b, &c, &[0.5, 0.5, 0.0]), None);
        let d = [0.0, 0.0, 1.0];
        let e = [1.0, 1.0, 1.0];
        // e lies on the circumsphere of the unit corner (zero weights).
        let l = |p: &[f64; 3]| [p[0], p[1], p[2], p[0] * p[0] + p[1] * p[1] + p[2] * p[2]];
        assert_eq!(conflict_lifted([&l(&a), &l(&b), &l(&c), &l(&d), &l(&e)], false), None);
    }
}
