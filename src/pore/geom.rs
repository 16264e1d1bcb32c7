//! Cell and facet geometry kernels: pure functions of sphere centres and radii, no state.
//!
//! **Model.** The pore space is cut by the regular triangulation of the grain centres (docs/method.md
//! §3-§4). A *cell* is a tetrahedron of four sphere centres; a *facet*
//! is a triangle of three sphere centres shared by two cells. Because the spheres are centred on
//! the facet plane, their sections by that plane are full (great) circles of radius R_k. The
//! kernels here give, for a cell: signed volume det[b-a, c-a, d-a]/6, the solid angles at its
//! vertices (Van Oosterom and Strackee 1983, docs/method.md §4.2), the dihedral angles at its edges, and its
//! power centre (weighted circumcentre, §4.5); for a facet: its interior angles, the part of
//! the triangle not covered by the circular sections (fluid area, §4.7), the inscribed throat
//! radius (Apollonius circle) and the Mayer-Stowe-Princen radius
//! (§4.6); for a throat: the PFV hydraulic radius and conductance A_f R_h^2 / (2 mu L) (§4.8, §7.1)
//! with the void volume and solid surface of the double pyramid between the facet and the two
//! power centres. Sphere-sphere lens and sphere-cap volumes complete the set.
//!
//! **Assumptions.** Points are sphere centres in \[m\], radii are >= 0 \[m\] (a radius of 0 marks a
//! wall point that has no section), weights of power centres are w = R^2 [m^2]. Sphere overlaps
//! are not corrected in the cell and pyramid volumes (the sector sum counts a lens
//! twice; the cell void volumes of `cells` add the lens back, §4.3); the facet fluid area does treat overlaps exactly. Degenerate input
//! (coincident or collinear points, flat cells) gives `None` or 0, never NaN or a panic.
//!
//! **Not for.** Predicates: orientation and in-sphere decisions belong to the exact predicates of
//! [`crate::tri`]; these kernels are floating-point constructions. Nor for partially saturated
//! (film) conductances, which live with the flow stage (docs/method.md §9).
//!
//! References: A. van Oosterom and J. Strackee (1983) IEEE Trans. Biomed. Eng. 30:125; Chareyre
//! et al. (2012) Transp. Porous Media 94:595 (PFV); Mason and Morrow (1991) J. Colloid Interface
//! Sci. 141:262 and Joekar-Niasar et al. (2010) (MS-P in a triangular throat).

pub use crate::dem::volume::{cap_volume, lens_volume};
use nalgebra::{Vector2, Vector3};
use std::f64::consts::PI;

/// Relative flatness below which a cell or facet counts as degenerate: |det| / (|a||b||c|) for a
/// cell, |a x b| / (|a||b|) for a facet (the sine of the angle the edges span). 1e-12 only rejects
/// configurations that are flat to rounding, so a nearly flat cell still gets its (distant) centre.
const FLAT_TOL: f64 = 1e-12;

/// Signed volume of the tetrahedron (a, b, c, d) [m^3]: det[b-a, c-a, d-a] / 6 = (b-a) . ((c-a) x
/// (d-a)) / 6, positive when (b-a, c-a, d-a) is right-handed (the cell volume is its absolute value, docs/method.md §4.2).
pub fn tet_volume_signed(a: &Vector3<f64>, b: &Vector3<f64>, c: &Vector3<f64>, d: &Vector3<f64>) -> f64 {
    (b - a).dot(&(c - a).cross(&(d - a))) / 6.0
}

/// Solid angle \[sr\] subtended at `apex` by the triangle (b, c, d), i.e. the solid angle of the
/// tetrahedron at that vertex (Van Oosterom and Strackee 1983; docs/method.md §4.2): with u, v, w the edge
/// vectors from the apex,
/// Omega = 2 atan2(|det[u v w]|, |u||v||w| + (u.v)|w| + (u.w)|v| + (v.w)|u|).
/// `atan2` keeps the result right when the denominator is negative (Omega > pi, a flat cell seen
/// from a vertex above the opposite face), where the reference code's `atan` is wrong. A
/// degenerate triangle gives 0, except when seen from a point inside it (2 pi). Range [0, 2 pi].
pub fn solid_angle(apex: &Vector3<f64>, b: &Vector3<f64>, c: &Vector3<f64>, d: &Vector3<f64>) -> f64 {
    let (u, v, w) = (b - apex, c - apex, d - apex);
    let (lu, lv, lw) = (u.norm(), v.norm(), w.norm());
    let num = u.dot(&v.cross(&w)).abs();
    let den = lu * lv * lw + u.dot(&v) * lw + u.dot(&w) * lv + v.dot(&w) * lu;
    2.0 * num.atan2(den)
}

/// Solid angles \[sr\] of a tetrahedron at its four vertices, in vertex order ([`solid_angle`] at
/// vertex k with the other three). The sector of sphere k inside the cell has volume
/// Omega_k R_k^3 / 3 and surface Omega_k R_k^2 (docs/method.md §4.3, §4.4).
pub fn solid_angles(tet: &[Vector3<f64>; 4]) -> [f64; 4] {
    let [p0, p1, p2, p3] = tet;
    [solid_angle(p0, p1, p2, p3), solid_angle(p1, p0, p2, p3), solid_angle(p2, p0, p1, p3), solid_angle(p3, p0, p1, p2)]
}

/// The six edges of a tetrahedron as vertex pairs, in the order used by [`dihedral_angles`].
pub const TET_EDGES: [(usize, usize); 6] = [(0, 1), (0, 2), (0, 3), (1, 2), (1, 3), (2, 3)];

/// Interior dihedral angles \[rad\] of a tetrahedron at its six edges, in the order of [`TET_EDGES`]:
/// (0,1), (0,2), (0,3), (1,2), (1,3), (2,3). At edge (i, j) with e = p_j - p_i and k, l the other
/// two vertices, n1 = e x (p_k - p_i) and n2 = e x (p_l - p_i) are the in-plane normals of the two
/// faces rotated by a right angle about e, so theta = atan2(|n1 x n2|, n1 . n2), which stays
/// accurate near 0 and pi (unlike acos). Regular tetrahedron: acos(1/3) at every edge. The solid
/// angle at a vertex is the spherical excess of its three dihedral angles, so
/// sum_vertices Omega = 2 sum_edges theta - 4 pi (Gauss-Bonnet for the tetrahedron).
pub fn dihedral_angles(tet: &[Vector3<f64>; 4]) -> [f64; 6] {
    TET_EDGES.map(|(i, j)| {
        let mut others = (0..4).filter(|&m| m != i && m != j);
        let (k, l) = (others.next().unwrap_or(0), others.next().unwrap_or(0));
        let e = tet[j] - tet[i];
        let n1 = e.cross(&(tet[k] - tet[i]));
        let n2 = e.cross(&(tet[l] - tet[i]));
        n1.cross(&n2).norm().atan2(n1.dot(&n2))
    })
}

/// Volume [m^3] of the part of a sphere of radius r \[m\] that lies beyond a plane at signed
/// distance `dist` \[m\] from its centre (the side the plane normal points to; dist < 0 when the
/// centre is beyond the plane): the cap of height h = r - dist, see [`cap_volume`]. 0 for
/// dist >= r, the whole sphere for dist <= -r.
pub fn sphere_plane_overlap(r: f64, dist: f64) -> f64 {
    cap_volume(r, r - dist)
}

/// Area [m^2] of the intersection (lens) of two circles of radii r1, r2 \[m\] at centre distance
/// d \[m\], the sum of two circular segments: L = r1^2 acos((d^2 + r1^2 - r2^2)/(2 d r1)) +
/// r2^2 acos((d^2 + r2^2 - r1^2)/(2 d r2)) - sqrt(K) / 2 with
/// K = (-d + r1 + r2)(d + r1 - r2)(d - r1 + r2)(d + r1 + r2); 0 for d >= r1 + r2,
/// pi min(r1, r2)^2 when one circle contains the other. Equal circles:
/// 2 r^2 acos(d / 2r) - (d/2) sqrt(4 r^2 - d^2). Negative radii count as 0, |d| is used.
pub fn lens_area(r1: f64, r2: f64, d: f64) -> f64 {
    let (r1, r2, d) = (r1.max(0.0), r2.max(0.0), d.abs());
    if d >= r1 + r2 {
        return 0.0;
    }
    if d <= (r1 - r2).abs() {
        let r = r1.min(r2);
        return PI * r * r;
    }
    let c1 = ((d * d + r1 * r1 - r2 * r2) / (2.0 * d * r1)).clamp(-1.0, 1.0);
    let c2 = ((d * d + r2 * r2 - r1 * r1) / (2.0 * d * r2)).clamp(-1.0, 1.0);
    let k = ((-d + r1 + r2) * (d + r1 - r2) * (d - r1 + r2) * (d + r1 + r2)).max(0.0);
    r1 * r1 * c1.acos() + r2 * r2 * c2.acos() - 0.5 * k.sqrt()
}

/// Power centre (weighted circumcentre) \[m\] of four weighted points (docs/method.md §4.5): the point x with
/// equal power |x - p_i|^2 - w_i to all four (w_i = R_i^2 [m^2] for spheres). Subtracting the
/// equation of p_0 from the others leaves the 3x3 linear system, with a_i = p_i - p_0 and
/// y = x - p_0, 2 a_i . y = |a_i|^2 - w_i + w_0 (i = 1, 2, 3), solved in closed form (Cramer):
/// y = (b_1 a_2 x a_3 + b_2 a_3 x a_1 + b_3 a_1 x a_2) / (2 a_1 . (a_2 x a_3)).
/// With equal weights it is the circumcentre. `None` when the cell is flat
/// (|det| <= 1e-12 |a_1||a_2||a_3|) or the result is not finite.
pub fn power_centre(p: &[Vector3<f64>; 4], w: &[f64; 4]) -> Option<Vector3<f64>> {
    let a = [p[1] - p[0], p[2] - p[0], p[3] - p[0]];
    let det = a[0].dot(&a[1].cross(&a[2]));
    let scale = a[0].norm() * a[1].norm() * a[2].norm();
    if det.is_nan() || det.abs() <= FLAT_TOL * scale {
        return None;
    }
    let b = [0, 1, 2].map(|i| a[i].norm_squared() - w[i + 1] + w[0]);
    let y = (a[1].cross(&a[2]) * b[0] + a[2].cross(&a[0]) * b[1] + a[0].cross(&a[1]) * b[2]) / (2.0 * det);
    let x = p[0] + y;
    x.iter().all(|c| c.is_finite()).then_some(x)
}

/// Power centre \[m\] of three weighted points within the plane of their triangle (used for
/// facets): the point x = p_0 + y in that plane with equal power |x - p_i|^2 - w_i to all three.
/// With a_i = p_i - p_0, n = a_1 x a_2 and b_i = |a_i|^2 - w_i + w_0, the conditions
/// 2 a_i . y = b_i (i = 1, 2) and n . y = 0 give y = (b_1 a_2 x n + b_2 n x a_1) / (2 |n|^2).
/// `None` when the points are collinear (|n| <= 1e-12 |a_1||a_2|) or the result is not finite.
pub fn power_centre_3(p: &[Vector3<f64>; 3], w: &[f64; 3]) -> Option<Vector3<f64>> {
    let (a1, a2) = (p[1] - p[0], p[2] - p[0]);
    let n = a1.cross(&a2);
    let n2 = n.norm_squared();
    if n2.is_nan() || n2.sqrt() <= FLAT_TOL * a1.norm() * a2.norm() {
        return None;
    }
    let b1 = a1.norm_squared() - w[1] + w[0];
    let b2 = a2.norm_squared() - w[2] + w[0];
    let y = (a2.cross(&n) * b1 + n.cross(&a1) * b2) / (2.0 * n2);
    let x = p[0] + y;
    x.iter().all(|c| c.is_finite()).then_some(x)
}

/// Area [m^2] of the triangle (x_0, x_1, x_2): |(x_1 - x_0) x (x_2 - x_0)| / 2.
pub fn triangle_area(x: &[Vector3<f64>; 3]) -> f64 {
    0.5 * (x[1] - x[0]).cross(&(x[2] - x[0])).norm()
}

/// Interior angles \[rad\] of the triangle (a, b, c) at a, b and c, each atan2(|u x v|, u . v) of
/// the two edge vectors leaving the vertex (accurate for angles near 0 and pi). They sum to pi
/// for a non-degenerate triangle; a vertex that coincides with another gets angle 0.
pub fn facet_angles(a: &Vector3<f64>, b: &Vector3<f64>, c: &Vector3<f64>) -> [f64; 3] {
    let angle = |o: &Vector3<f64>, p: &Vector3<f64>, q: &Vector3<f64>| {
        let (u, v) = (p - o, q - o);
        u.cross(&v).norm().atan2(u.dot(&v))
    };
    [angle(a, b, c), angle(b, c, a), angle(c, a, b)]
}

/// The facet in an orthonormal frame of its plane: x_0 at the origin, x_1 on the +x axis, x_2 in
/// the upper half-plane, so the vertices run counter-clockwise. `None` when collinear.
fn facet_frame(x: &[Vector3<f64>; 3]) -> Option<[Vector2<f64>; 3]> {
    let (a1, a2) = (x[1] - x[0], x[2] - x[0]);
    let n = a1.cross(&a2);
    let (l1, ln) = (a1.norm(), n.norm());
    if ln.is_nan() || ln <= FLAT_TOL * l1 * a2.norm() {
        return None;
    }
    let e1 = a1 / l1;
    let e2 = n.cross(&e1) / ln;
    Some([Vector2::zeros(), Vector2::new(l1, 0.0), Vector2::new(a2.dot(&e1), a2.dot(&e2))])
}

/// 2-D cross product (z component of u x v).
fn cross2(u: &Vector2<f64>, v: &Vector2<f64>) -> f64 {
    u.x * v.y - u.y * v.x
}

/// Area of (union of the discs) intersected with the counter-clockwise triangle `p`, exactly, by
/// Green's theorem: area = (1/2) closed-integral (x dy - y dx) over the boundary of the region,
/// which consists of (i) arcs of each circle that lie inside the triangle and outside the other
/// discs, run counter-clockwise about their centre, and (ii) pieces of the triangle edges that lie
/// inside some disc, run counter-clockwise about the triangle. Circles and edges are split at all
/// their mutual intersection points; each piece is kept or dropped by testing its midpoint.
fn covered_area(p: &[Vector2<f64>; 3], r: &[f64; 3]) -> f64 {
    let edge = |k: usize| (p[k], p[(k + 1) % 3]);
    let inside_tri = |q: &Vector2<f64>| {
        (0..3).all(|k| {
            let (a, b) = edge(k);
            cross2(&(b - a), &(q - a)) >= 0.0
        })
    };
    let in_disc = |q: &Vector2<f64>, m: usize| r[m] > 0.0 && (q - p[m]).norm_squared() < r[m] * r[m];
    // Parameters t in [0, 1] where the segment a + t (b - a) meets circle m.
    let seg_circle = |a: &Vector2<f64>, b: &Vector2<f64>, m: usize| -> [Option<f64>; 2] {
        let e = b - a;
        let f = a - p[m];
        let (qa, qb, qc) = (e.norm_squared(), e.dot(&f), f.norm_squared() - r[m] * r[m]);
        let disc = qb * qb - qa * qc;
        if r[m] <= 0.0 || qa == 0.0 || disc < 0.0 {
            return [None, None];
        }
        let sq = disc.sqrt();
        [(-qb - sq) / qa, (-qb + sq) / qa].map(|t| (0.0..=1.0).contains(&t).then_some(t))
    };

    let mut twice_area = 0.0;
    // (i) circle arcs.
    for m in 0..3 {
        let rm = r[m];
        if rm <= 0.0 {
            continue;
        }
        let c = p[m];
        let mut ang = [0.0f64; 10];
        let mut n = 0;
        let mut push = |q: Vector2<f64>| {
            let d = q - c;
            let t = d.y.atan2(d.x);
            ang[n] = if t < 0.0 { t + 2.0 * PI } else { t };
            n += 1;
        };
        for k in 0..3 {
            let (a, b) = edge(k);
            for t in seg_circle(&a, &b, m).into_iter().flatten() {
                push(a + (b - a) * t);
            }
        }
        for o in (0..3).filter(|&o| o != m && r[o] > 0.0) {
            let dv = p[o] - c;
            let d = dv.norm();
            if d >= rm + r[o] || d <= (rm - r[o]).abs() {
                continue;
            }
            let along = (d * d + rm * rm - r[o] * r[o]) / (2.0 * d);
            let h = (rm * rm - along * along).max(0.0).sqrt();
            let (u, perp) = (dv / d, Vector2::new(-dv.y, dv.x) / d);
            push(c + u * along + perp * h);
            push(c + u * along - perp * h);
        }
        let ang = &mut ang[..n];
        ang.sort_unstable_by(f64::total_cmp);
        for i in 0..n.max(1) {
            let (a0, a1) = match n {
                0 => (0.0, 2.0 * PI),
                _ => (ang[i], if i + 1 < n { ang[i + 1] } else { ang[0] + 2.0 * PI }),
            };
            if a1 - a0 <= 0.0 {
                continue;
            }
            let mid = 0.5 * (a0 + a1);
            let q = c + Vector2::new(mid.cos(), mid.sin()) * rm;
            if inside_tri(&q) && !(0..3).any(|o| o != m && in_disc(&q, o)) {
                twice_area += rm * rm * (a1 - a0) + rm * c.x * (a1.sin() - a0.sin()) - rm * c.y * (a1.cos() - a0.cos());
            }
        }
    }
    // (ii) triangle edge pieces inside a disc.
    for k in 0..3 {
        let (a, b) = edge(k);
        let mut ts = [0.0f64; 8];
        ts[1] = 1.0;
        let mut n = 2;
        for m in 0..3 {
            for t in seg_circle(&a, &b, m).into_iter().flatten() {
                ts[n] = t;
                n += 1;
            }
        }
        let ts = &mut ts[..n];
        ts.sort_unstable_by(f64::total_cmp);
        for w in ts.windows(2) {
            let (q0, q1) = (a + (b - a) * w[0], a + (b - a) * w[1]);
            let mid = (q0 + q1) * 0.5;
            if w[1] > w[0] && (0..3).any(|m| in_disc(&mid, m)) {
                twice_area += cross2(&q0, &q1);
            }
        }
    }
    0.5 * twice_area
}

/// Part [m^2] of the facet triangle covered by the circular sections of its three spheres (radii
/// r \[m\]; 0 = wall point, no section), computed exactly (see [`facet_fluid_area`]).
pub fn facet_solid_area(x: &[Vector3<f64>; 3], r: &[f64; 3]) -> f64 {
    if let Some(a) = sectors_less_lenses(x, r) {
        return a.clamp(0.0, triangle_area(x));
    }
    match facet_frame(x) {
        Some(p) => covered_area(&p, r).clamp(0.0, triangle_area(x)),
        None => 0.0,
    }
}

/// [`facet_solid_area`] in closed form for the usual facet, or `None` when it is not one: each
/// section is the sector of its circle at its vertex (the circle stays clear of the opposite
/// edge, r_m <= h_m), and two sections that overlap do so in half their lens, which lies inside
/// both sectors and apart from any other lens. The lens of circles i and j at distance d is shallow
/// (d^2 >= r_i^2 + r_j^2: seen from i it spans the angle alpha_i of their crossing point from the
/// edge, cos alpha_i = (d^2 + r_i^2 - r_j^2) / (2 d r_i)), and at each vertex the alphas of its two
/// lenses add up to at most its angle theta. Then the area is sum (1/2) r_m^2 theta_m minus the
/// half-lenses, (1/2) sum over their two circles of r^2 (alpha - sin alpha cos alpha). The general
/// boundary integral gives the same to round-off (test) at several times the cost.
fn sectors_less_lenses(x: &[Vector3<f64>; 3], r: &[f64; 3]) -> Option<f64> {
    let e = [x[1] - x[0], x[2] - x[1], x[0] - x[2]];
    // Edge k joins vertices k and k + 1.
    let len = [e[0].norm(), e[1].norm(), e[2].norm()];
    let twice_area = e[0].cross(&e[2]).norm();
    if !(twice_area > 0.0) || len.iter().any(|&l| !(l > 0.0)) {
        return None;
    }
    let mut area = 0.0;
    let mut theta = [0.0; 3];
    for m in 0..3 {
        if r[m] <= 0.0 {
            continue;
        }
        // The opposite edge is edge m + 1; the edges at m are m (outgoing) and m + 2 (incoming).
        if r[m] > twice_area / len[(m + 1) % 3] {
            return None;
        }
        let c = (-e[(m + 2) % 3].dot(&e[m]) / (len[m] * len[(m + 2) % 3])).clamp(-1.0, 1.0);
        theta[m] = c.acos();
        area += 0.5 * r[m] * r[m] * theta[m];
    }
    // The lens angles used at each vertex.
    let mut used = [0.0; 3];
    for k in 0..3 {
        let (i, j) = (k, (k + 1) % 3);
        let d = len[k];
        if r[i] <= 0.0 || r[j] <= 0.0 || d >= r[i] + r[j] {
            continue;
        }
        if d * d < r[i] * r[i] + r[j] * r[j] {
            return None;
        }
        let half_segment = |ra: f64, rb: f64| {
            let ca = ((d * d + ra * ra - rb * rb) / (2.0 * d * ra)).clamp(-1.0, 1.0);
            let a = ca.acos();
            (a, ra * ra * (a - ca * (1.0 - ca * ca).max(0.0).sqrt()))
        };
        let (ai, si) = half_segment(r[i], r[j]);
        let (aj, sj) = half_segment(r[j], r[i]);
        used[i] += ai;
        used[j] += aj;
        area -= 0.5 * (si + sj);
    }
    (0..3).all(|m| used[m] <= theta[m]).then_some(area)
}

/// Area [m^2] of the intersection of three discs (centres c \[m\], radii r \[m\]), exact: by
/// Green's theorem along its boundary, the arcs of each circle that lie in the other two discs.
/// Each circle is split at its intersections with the others and each piece kept when its
/// midpoint lies in both other discs; a circle that meets neither is kept whole when inside both.
pub fn disc_intersection_area(c: &[Vector2<f64>; 3], r: &[f64; 3]) -> f64 {
    if r.iter().any(|&x| !(x > 0.0)) {
        return 0.0;
    }
    let in_disc = |q: &Vector2<f64>, m: usize| (q - c[m]).norm_squared() <= r[m] * r[m];
    let mut twice = 0.0;
    for i in 0..3 {
        let others = [(i + 1) % 3, (i + 2) % 3];
        let mut cuts: Vec<f64> = Vec::with_capacity(4);
        for &j in &others {
            let e = c[j] - c[i];
            let d = e.norm();
            if d == 0.0 || d >= r[i] + r[j] || d <= (r[i] - r[j]).abs() {
                continue;
            }
            let k = ((r[i] * r[i] + d * d - r[j] * r[j]) / (2.0 * r[i] * d)).clamp(-1.0, 1.0);
            let (phi, a) = (e.y.atan2(e.x), k.acos());
            cuts.extend([phi - a, phi + a]);
        }
        let point = |t: f64| c[i] + Vector2::new(t.cos(), t.sin()) * r[i];
        let arc = |t0: f64, t1: f64| {
            // 2 x (1/2) integral of (x dy - y dx) along the arc from t0 to t1.
            r[i] * r[i] * (t1 - t0) + r[i] * (c[i].x * (t1.sin() - t0.sin()) - c[i].y * (t1.cos() - t0.cos()))
        };
        let keep = |t: f64| others.iter().all(|&m| in_disc(&point(t), m));
        if cuts.is_empty() {
            if keep(0.0) {
                twice += arc(0.0, 2.0 * PI);
            }
            continue;
        }
        let mut ts: Vec<f64> = cuts.iter().map(|t| t.rem_euclid(2.0 * PI)).collect();
        ts.sort_by(f64::total_cmp);
        for k in 0..ts.len() {
            let t0 = ts[k];
            let t1 = if k + 1 < ts.len() { ts[k + 1] } else { ts[0] + 2.0 * PI };
            if t1 > t0 && keep(0.5 * (t0 + t1)) {
                twice += arc(t0, t1);
            }
        }
    }
    (0.5 * twice).max(0.0)
}

/// Volume [m^3] of the intersection of three balls (centres p \[m\], radii r \[m\]): the integral over
/// the height z above the plane of the centres of the area of the three discs of radii
/// sqrt(r^2 - z^2) there ([`disc_intersection_area`]), twice the upper half by symmetry. The top of
/// the region, where the discs stop meeting, is found by bisection; the area, continuous and
/// vanishing there, is integrated by Gauss-Legendre on four panels of eight points (relative error
/// below 1e-4 on the cases of the tests). 0 when the balls have no common point.
pub fn triple_ball_volume(p: &[Vector3<f64>; 3], r: &[f64; 3]) -> f64 {
    let n = (p[1] - p[0]).cross(&(p[2] - p[0]));
    let (e1, e2) = if n.norm_squared() > 0.0 {
        let e1 = (p[1] - p[0]).normalize();
        (e1, n.normalize().cross(&e1))
    } else {
        // Collinear centres: any plane through the line.
        let u = (p[1] - p[0]).try_normalize(0.0).or_else(|| (p[2] - p[0]).try_normalize(0.0)).unwrap_or_else(Vector3::x);
        let t = if u.x.abs() < 0.9 { Vector3::x() } else { Vector3::y() };
        (u, u.cross(&t).normalize())
    };
    let c = p.map(|q| Vector2::new((q - p[0]).dot(&e1), (q - p[0]).dot(&e2)));
    let area = |z: f64| disc_intersection_area(&c, &r.map(|x| (x * x - z * z).max(0.0).sqrt()));
    let h = r.iter().copied().fold(f64::INFINITY, f64::min);
    let meet = |z: f64| {
        let rz = r.map(|x| (x * x - z * z).max(0.0).sqrt());
        (0..3).all(|i| (0..3).all(|j| i == j || (c[i] - c[j]).norm() < rz[i] + rz[j])) && area(z) > 0.0
    };
    2.0 * section_integral(area, meet, h)
}

/// Volume [m^3] of the part of the lens of two balls (radii ra, rb \[m\]) beyond a plane: the
/// centres lie at signed distances da, db \[m\] before the plane (positive: on the near side) and
/// dpar \[m\] apart along it. The sections parallel to the plane at depth t beyond it are discs of
/// radii sqrt(r^2 - (d + t)^2), whose common area is [`lens_area`]; integrated over t as in
/// [`triple_ball_volume`].
pub fn lens_beyond_plane(ra: f64, rb: f64, da: f64, db: f64, dpar: f64) -> f64 {
    let rho = |r: f64, d: f64, t: f64| (r * r - (d + t) * (d + t)).max(0.0).sqrt();
    let area = |t: f64| lens_area(rho(ra, da, t), rho(rb, db, t), dpar);
    let meet = |t: f64| rho(ra, da, t) + rho(rb, db, t) > dpar && area(t) > 0.0;
    let h = (ra - da).min(rb - db);
    if !(h > 0.0) {
        return 0.0;
    }
    section_integral(area, meet, h)
}

/// The integral over [0, h] of a section area `area(z)` that is positive while `meet(z)` holds
/// (from z = 0 up to some top) and 0 beyond: the top is found by bisection and the area,
/// continuous and vanishing there, integrated by Gauss-Legendre on four panels of eight points.
fn section_integral(area: impl Fn(f64) -> f64, meet: impl Fn(f64) -> bool, h: f64) -> f64 {
    if !(h > 0.0) || !meet(0.0) {
        return 0.0;
    }
    let (mut lo, mut hi) = (0.0, h);
    for _ in 0..60 {
        let mid = 0.5 * (lo + hi);
        if meet(mid) {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    const X: [f64; 4] = [0.1834346424956498, 0.5255324099163290, 0.7966664774136267, 0.9602898564975363];
    const W: [f64; 4] = [0.3626837833783620, 0.3137066458778873, 0.2223810344533745, 0.1012285362903763];
    let panels = 4;
    let width = hi / panels as f64;
    let mut v = 0.0;
    for k in 0..panels {
        let mid = (k as f64 + 0.5) * width;
        for (x, w) in X.iter().zip(&W) {
            v += w * (area(mid - 0.5 * width * x) + area(mid + 0.5 * width * x));
        }
    }
    // Each panel's Gauss sum is over [-1, 1]: times width / 2.
    v * 0.5 * width
}

/// Fluid cross-section [m^2] of a facet (docs/method.md §4.7): the part of the triangle of sphere centres x
/// \[m\] not covered by the circular sections of radii r \[m\] (0 = wall point, no section).
///
/// Spec 4.1 writes A_f = A_tri - sum_k theta_k R_k^2 / 2 + S0 (theta_k the facet angle at k, see
/// [`facet_angles`]). By inclusion-exclusion, A_f = A_tri - sum_k |D_k n T| + sum_pairs
/// |D_i n D_j n T| - |D_A n D_B n D_C n T| (D disc, T triangle). The sector term equals
/// theta_k R_k^2 / 2 while R_k does not reach the opposite edge; the triangle is the intersection
/// of the wedges at i and j, so for an overlapping pair the half of the 2-D lens on the triangle's
/// side of edge ij (area [`lens_area`] / 2) lies in T as long as it stays inside both wedges (its
/// angular extent seen from i, at most the angle of the circle intersection point, is below
/// theta_i, and likewise at j): then S0 = sum_overlapping pairs lens_area(R_i, R_j, d_ij) / 2,
/// which is the usual DEM case of small overlaps. Rather than test these conditions, the area is
/// computed exactly for any radii: the covered part is integrated by Green's theorem along its
/// boundary (arcs of the circles inside the triangle and outside the other discs, plus the
/// pieces of the edges inside a disc), which reduces to the formula above in that case and stays
/// right for large overlaps, sections reaching past the opposite edge and triple overlaps. The
/// result lies in [0, A_tri]; a collinear facet gives 0.
pub fn facet_fluid_area(x: &[Vector3<f64>; 3], r: &[f64; 3]) -> f64 {
    (triangle_area(x) - facet_solid_area(x, r)).max(0.0)
}

/// Circle \[m\] in the facet plane externally tangent to the three sections (docs/method.md §4.6),
/// as (centre in 3-D, radius); see [`inscribed_throat_radius`]. `None` when the facet is
/// collinear or the sections leave no gap.
pub fn inscribed_throat_circle(x: &[Vector3<f64>; 3], r: &[f64; 3]) -> Option<(Vector3<f64>, f64)> {
    let p = facet_frame(x)?;
    let r = r.map(|v| v.max(0.0));
    // 2 a_k . y = |a_k|^2 - R_k^2 + R_0^2 - 2 rho (R_k - R_0), k = 1, 2, with y = centre - p_0.
    let (a1, a2) = (p[1], p[2]);
    let det = cross2(&a1, &a2);
    let solve = |b1: f64, b2: f64| Vector2::new(b1 * a2.y - b2 * a1.y, a1.x * b2 - a2.x * b1) / det;
    let u = solve(
        0.5 * (a1.norm_squared() - r[1] * r[1] + r[0] * r[0]),
        0.5 * (a2.norm_squared() - r[2] * r[2] + r[0] * r[0]),
    );
    let v = solve(r[0] - r[1], r[0] - r[2]);
    // |u + rho v|^2 = (rho + R_0)^2  <=>  qa rho^2 + 2 qb rho + qc = 0.
    let qa = v.norm_squared() - 1.0;
    let qb = u.dot(&v) - r[0];
    let qc = u.norm_squared() - r[0] * r[0];
    let disc = qb * qb - qa * qc;
    if disc.is_nan() || disc < 0.0 {
        return None;
    }
    let q = -(qb + qb.signum() * disc.sqrt());
    let roots = [q / qa, qc / q];
    let scale = a1.norm().max(a2.norm());
    let inside = |y: &Vector2<f64>| {
        (0..3).all(|k| {
            let (a, b) = (p[k], p[(k + 1) % 3]);
            cross2(&(b - a), &(y - a)) >= -1e-12 * scale * scale
        })
    };
    let mut best: Option<(bool, f64, Vector2<f64>)> = None;
    for rho in roots.into_iter().filter(|rho| rho.is_finite() && *rho > 0.0) {
        let y = u + v * rho;
        let cand = (inside(&y), rho, y);
        best = match best {
            None => Some(cand),
            Some(b) if (cand.0 && !b.0) || (cand.0 == b.0 && cand.1 < b.1) => Some(cand),
            keep => keep,
        };
    }
    let (_, rho, y) = best?;
    let e1 = (x[1] - x[0]).normalize();
    let n = (x[1] - x[0]).cross(&(x[2] - x[0]));
    let e2 = n.cross(&e1).normalize();
    Some((x[0] + e1 * y.x + e2 * y.y, rho))
}

/// Inscribed throat radius \[m\] of a facet (docs/method.md §4.6): the radius rho of the circle in
/// the facet plane externally tangent to the three circular sections (Apollonius problem),
/// |c - x_k| = rho + R_k for k = 0, 1, 2. Subtracting the k = 0 equation from the others gives
/// two equations linear in the centre for given rho, so c = u + rho v (u is the facet power
/// centre); substituting into |c - x_0| = rho + R_0 leaves a quadratic in rho, solved in the
/// cancellation-free form. Among its positive roots the one whose centre lies in the triangle
/// (the gap between the sections) is taken, the smaller if both do; if none does (obtuse
/// facets) the smaller positive root. Radii of 0 (wall points) are allowed; overlapping
/// sections give a smaller gap by the same equations. Returns 0 when the sections close the
/// facet (no positive root) or the facet is collinear. Three touching equal circles of radius R:
/// (2/sqrt(3) - 1) R; equal radii in general: circumradius - R.
pub fn inscribed_throat_radius(x: &[Vector3<f64>; 3], r: &[f64; 3]) -> f64 {
    inscribed_throat_circle(x, r).map_or(0.0, |(_, rho)| rho)
}

/// Mayer-Stowe-Princen force balance in a triangular throat (docs/method.md §4.6), for meniscus
/// radius `rho`; `e[k]` is the length of the edge opposite vertex k, `th[k]` the facet angle.
fn msp_delta_f(e: &[f64; 3], r: &[f64; 3], th: &[f64; 3], a_void: f64, rho: f64) -> f64 {
    let acos = |c: f64| c.clamp(-1.0, 1.0).acos();
    let (mut l_nw, mut wet) = (0.0, 0.0);
    let mut contact = [0.0; 3];
    for k in 0..3 {
        let (i, j) = ((k + 1) % 3, (k + 2) % 3);
        let (ri, rj, ek) = (r[i] + rho, r[j] + rho, e[k]);
        let omega = acos((ri * ri + rj * rj - ek * ek) / (2.0 * ri * rj));
        let alpha_i = acos((ri * ri + ek * ek - rj * rj) / (2.0 * ri * ek));
        let alpha_j = acos((rj * rj + ek * ek - ri * ri) / (2.0 * rj * ek));
        l_nw += rho * omega;
        contact[i] += alpha_i;
        contact[j] += alpha_j;
        wet += 0.5 * ri * rj * omega.sin() - 0.5 * (rho * rho * omega + r[i] * r[i] * alpha_i + r[j] * r[j] * alpha_j);
    }
    let l_ns: f64 = (0..3).map(|k| r[k] * (th[k] - contact[k])).sum();
    l_nw + l_ns - (a_void - wet) / rho
}

/// Mayer-Stowe-Princen throat radius \[m\] (docs/method.md §4.6, zero contact angle; entry pressure
/// gamma / rho): the radius of the 2-D air-water arcs in the facet for which the capillary force
/// balances, Delta F(rho) = L_nw + L_ns - A_n / rho = 0. For each sphere pair (i, j) at distance
/// e, a meniscus circle of radius rho tangent to both closes the triangle (R_i + rho, R_j + rho,
/// e); the law of cosines gives its opening angle omega_ij at the meniscus centre and the contact
/// angles alpha at i and j. L_nw = rho sum omega_ij (air-water arcs); L_ns = sum_k R_k (theta_k -
/// sum of the two alpha at k) (grain perimeter in contact with air); each corner holds water of
/// area = triangle (i, j, meniscus centre) - the three sectors; A_n = A_void - sum corners with
/// A_void = A_tri - sum_k theta_k R_k^2 / 2 (the half-lenses that this counts twice for
/// overlapping grains are counted twice in the corners too, so A_n is right for small overlaps).
///
/// Root: bisection between r_min = the largest half-gap (e - R_i - R_j)/2 over the pairs and
/// r_max = [`inscribed_throat_radius`] (where Delta F = pi r_max > 0, the three menisci merging
/// into the inscribed circle), to 1e-13 r_max (the reference's 1e-6 is needlessly loose at this cost).
/// When all pairs touch or overlap, r_min = 1e-9 r_max (the reference code uses an absolute
/// 1e-11 m; a relative floor keeps the function scale-free, and Delta F -> -inf as rho -> 0 so
/// the root does not depend on it). Fallbacks (docs/method.md §4.6), in order: Delta F(r_min) >
/// Delta F(r_max) or Delta F(r_max) < 0 -> r_max; Delta F(r_min) > 0 -> r_min. A facet with a
/// zero radius (wall point) gets r_max, as the reference's boundary facets do; 0 when r_max is 0.
/// Three touching equal spheres of radius R: about 0.08834 R (inscribed 0.1547 R).
pub fn msp_throat_radius(x: &[Vector3<f64>; 3], r: &[f64; 3]) -> f64 {
    let r_max = inscribed_throat_radius(x, r);
    if r_max <= 0.0 || r.iter().any(|&v| v <= 0.0) {
        return r_max;
    }
    let e = [(x[1] - x[2]).norm(), (x[2] - x[0]).norm(), (x[0] - x[1]).norm()];
    let th = facet_angles(&x[0], &x[1], &x[2]);
    let a_void = triangle_area(x) - (0..3).map(|k| 0.5 * th[k] * r[k] * r[k]).sum::<f64>();
    let half_gap = (0..3).map(|k| 0.5 * (e[k] - r[(k + 1) % 3] - r[(k + 2) % 3])).fold(f64::NEG_INFINITY, f64::max);
    let r_min = half_gap.max(1e-9 * r_max);
    if r_min >= r_max {
        return r_max;
    }
    let f = |rho: f64| msp_delta_f(&e, r, &th, a_void, rho);
    let (f_min, f_max) = (f(r_min), f(r_max));
    if f_min > f_max || f_max < 0.0 {
        return r_max;
    }
    if f_min > 0.0 {
        return r_min;
    }
    let (mut lo, mut hi) = (r_min, r_max);
    for _ in 0..200 {
        if hi - lo <= 1e-13 * r_max {
            break;
        }
        let mid = 0.5 * (lo + hi);
        if f(mid) < 0.0 {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    0.5 * (lo + hi)
}

/// Hydraulic radius \[m\] R_h = V_f / S_f of a throat region (docs/method.md §4.8): void volume
/// V_f [m^3] over the solid surface S_f [m^2] that bounds it. A region without void or without
/// solid surface (V_f <= 0 or S_f <= 0: a facet of wall vertices only, or a flat cell whose power
/// centres crossed) gets R_h = 0, so its PFV conductance is 0 (no grain surface, nothing in the PFV
/// model sets its resistance); never NaN or infinity.
pub fn hydraulic_radius(void_volume: f64, solid_surface: f64) -> f64 {
    if solid_surface > 0.0 && void_volume > 0.0 {
        void_volume / solid_surface
    } else {
        0.0
    }
}

/// Saturated PFV conductance of a facet times the viscosity [m^3] (Chareyre et al. 2012;
/// docs/method.md §7.1): A_f R_h^2 / (2 L), so that k = factor / mu [m^3/(Pa s)]
/// ([`pfv_conductance`]). A_f is the fluid area [m^2], R_h the hydraulic radius \[m\], L the distance
/// between the two power centres \[m\], floored at `length_floor` hydraulic diameters 2 R_h (the case
/// key `pores.throat_length_floor`, default 1; the reference code uses 1e-6). 0 when A_f or R_h is
/// not positive.
pub fn pfv_conductance_factor(fluid_area: f64, hydraulic_radius: f64, length: f64, length_floor: f64) -> f64 {
    if !(fluid_area > 0.0 && hydraulic_radius > 0.0) {
        return 0.0;
    }
    let l = length.max(length_floor * 2.0 * hydraulic_radius);
    if !(l > 0.0) {
        return 0.0;
    }
    fluid_area * hydraulic_radius * hydraulic_radius / (2.0 * l)
}

/// Saturated PFV throat conductance [m^3/(Pa s)]: [`pfv_conductance_factor`] over the dynamic
/// viscosity mu [Pa s] (> 0), k = A_f (2 R_h)^2 / (8 mu L) = A_f R_h^2 / (2 mu L). A circular tube
/// (A_f = pi r^2, R_h = r/2) gives [`poiseuille_tube_conductance`].
pub fn pfv_conductance(fluid_area: f64, hydraulic_radius: f64, length: f64, length_floor: f64, viscosity: f64) -> f64 {
    pfv_conductance_factor(fluid_area, hydraulic_radius, length, length_floor) / viscosity
}

/// Hagen-Poiseuille conductance [m^3/(Pa s)] of a circular tube of radius r \[m\] and length L \[m\]
/// for viscosity mu [Pa s]: k = pi r^4 / (8 mu L). For tests of [`pfv_conductance`].
pub fn poiseuille_tube_conductance(r: f64, length: f64, viscosity: f64) -> f64 {
    PI * r.powi(4) / (8.0 * viscosity * length)
}

/// Void volume and solid surface of one side of a throat region.
#[derive(Clone, Copy, Debug, PartialEq, Default)]
pub struct HalfPyramid {
    /// Void volume of the pyramid, sphere sectors removed [m^3]; negative when the apex lies on
    /// the far side of the facet.
    pub void_volume: f64,
    /// Surface of the facet spheres inside the pyramid [m^2], with the same sign.
    pub solid_surface: f64,
}

/// The half of a throat region that lies in one cell (docs/method.md §4.8): the triangular pyramid
/// with base the facet (sphere centres `x` \[m\], radii `r` \[m\]; 0 for a wall vertex) and apex the
/// cell's power centre `apex` \[m\], minus the sphere sectors inside it. `side` is +1 or -1 after the
/// orientation of the facet towards the cell's own fourth vertex, so that the volume is positive when
/// the power centre lies on the cell's side of the facet and negative when it has crossed over (a
/// flat or obtuse cell). The two halves of a facet add up to the region between the two power
/// centres, whose void over its solid surface is the hydraulic radius ([`hydraulic_radius`]).
///
/// **Approximation**: the sphere inside the pyramid is taken as the sector Omega_k R_k^3 / 3 with
/// surface Omega_k R_k^2 (Omega_k the pyramid's solid angle at x_k, [`solid_angle`]), exact only when
/// the sphere does not reach the pyramid face opposite x_k; lenses between the facet spheres count
/// twice.
pub fn half_pyramid(x: &[Vector3<f64>; 3], r: &[f64; 3], apex: &Vector3<f64>, side: f64) -> HalfPyramid {
    let vol = tet_volume_signed(&x[0], &x[1], &x[2], apex) * side;
    let mut sv = 0.0;
    let mut ss = 0.0;
    for k in 0..3 {
        if r[k] > 0.0 {
            let (o1, o2) = ((k + 1) % 3, (k + 2) % 3);
            let o = solid_angle(&x[k], &x[o1], &x[o2], apex);
            sv += o * r[k].powi(3) / 3.0;
            ss += o * r[k] * r[k];
        }
    }
    let sg = if vol < 0.0 { -1.0 } else { 1.0 };
    HalfPyramid { void_volume: vol - sg * sv, solid_surface: sg * ss }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::FRAC_PI_3;

    fn v(x: f64, y: f64, z: f64) -> Vector3<f64> {
        Vector3::new(x, y, z)
    }

    /// Regular tetrahedron of edge 1, right-handed.
    fn regular_tet() -> [Vector3<f64>; 4] {
        [
            v(0.0, 0.0, 0.0),
            v(1.0, 0.0, 0.0),
            v(0.5, 3f64.sqrt() / 2.0, 0.0),
            v(0.5, 3f64.sqrt() / 6.0, (2.0f64 / 3.0).sqrt()),
        ]
    }

    /// Equilateral facet of side 2 in a tilted plane (to exercise the frame), with its centre.
    fn tilted_equilateral(side: f64) -> [Vector3<f64>; 3] {
        let rot = nalgebra::Rotation3::from_euler_angles(0.3, -0.7, 1.1);
        let o = v(0.2, -1.3, 0.7);
        let h = side * 3f64.sqrt() / 2.0;
        [v(0.0, 0.0, 0.0), v(side, 0.0, 0.0), v(0.5 * side, h, 0.0)].map(|p| o + rot * p)
    }

    fn rel(a: f64, b: f64) -> f64 {
        (a - b).abs() / b.abs()
    }

    #[test]
    fn the_closed_form_of_the_solid_area_agrees_with_the_boundary_integral() {
        use rand::{Rng, SeedableRng};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
        let (mut fast, mut total) = (0, 0);
        for _ in 0..20000 {
            let x: [Vector3<f64>; 3] = std::array::from_fn(|_| Vector3::new(rng.gen_range(0.0..2.0), rng.gen_range(0.0..2.0), rng.gen_range(0.0..0.5)));
            let r: [f64; 3] = std::array::from_fn(|_| if rng.gen_bool(0.1) { 0.0 } else { rng.gen_range(0.1..1.2) });
            let Some(p) = facet_frame(&x) else { continue };
            total += 1;
            let exact = covered_area(&p, &r).clamp(0.0, triangle_area(&x));
            if let Some(a) = sectors_less_lenses(&x, &r) {
                fast += 1;
                assert!((a - exact).abs() <= 1e-12 * triangle_area(&x), "{a} vs {exact} for {x:?} {r:?}");
            }
        }
        assert!(fast > total / 10, "the closed form served {fast} of {total}");
    }

    #[test]
    fn tet_volume_of_unit_corner_and_orientation() {
        // Corner tetrahedron of the unit cube: 1/6; swapping two vertices flips the sign.
        let (o, x, y, z) = (v(0.0, 0.0, 0.0), v(1.0, 0.0, 0.0), v(0.0, 1.0, 0.0), v(0.0, 0.0, 1.0));
        assert!((tet_volume_signed(&o, &x, &y, &z) - 1.0 / 6.0).abs() < 1e-16);
        assert!((tet_volume_signed(&o, &y, &x, &z) + 1.0 / 6.0).abs() < 1e-16);
        // Regular tetrahedron of edge 1: 1/(6 sqrt 2).
        let t = regular_tet();
        assert!(rel(tet_volume_signed(&t[0], &t[1], &t[2], &t[3]), 1.0 / (6.0 * 2f64.sqrt())) < 1e-14);
    }

    #[test]
    fn solid_angles_of_cube_corner_and_regular_tet() {
        // Octant: 4 pi / 8 = pi/2.
        let (o, x, y, z) = (v(0.0, 0.0, 0.0), v(1.0, 0.0, 0.0), v(0.0, 1.0, 0.0), v(0.0, 0.0, 1.0));
        assert!((solid_angle(&o, &x, &y, &z) - PI / 2.0).abs() < 1e-14);
        // Regular tetrahedron: 3 acos(1/3) - pi = 0.5512855984...
        let expect = 3.0 * (1.0f64 / 3.0).acos() - PI;
        for om in solid_angles(&regular_tet()) {
            assert!((om - expect).abs() < 1e-14, "{om}");
        }
    }

    #[test]
    fn solid_angle_above_pi_for_flat_cell() {
        // Apex just above the centroid of an equilateral triangle sees almost a half-space; an
        // atan-based formula would return a small angle here. Exact value from the three
        // dihedral angles (spherical excess) of the same cell.
        let t = regular_tet();
        let c = (t[0] + t[1] + t[2]) / 3.0;
        let tet = [t[0], t[1], t[2], c + v(0.0, 0.0, 1e-3)];
        let om = solid_angles(&tet);
        let th = dihedral_angles(&tet);
        assert!(om[3] > 2.0 * PI - 0.05 && om[3] < 2.0 * PI, "{}", om[3]);
        // Vertex 3 touches edges (0,3), (1,3), (2,3): indices 2, 4, 5.
        assert!((om[3] - (th[2] + th[4] + th[5] - PI)).abs() < 1e-12);
    }

    #[test]
    fn dihedral_angles_regular_and_gauss_bonnet() {
        for th in dihedral_angles(&regular_tet()) {
            assert!((th - (1.0f64 / 3.0).acos()).abs() < 1e-14, "{th}");
        }
        // The identity on a few arbitrary cells, including a sliver.
        let cells = [
            regular_tet(),
            [v(0.0, 0.0, 0.0), v(1.0, 0.0, 0.0), v(0.0, 1.0, 0.0), v(0.0, 0.0, 1.0)],
            [v(0.1, -0.3, 0.2), v(2.0, 0.4, -0.1), v(0.7, 1.9, 0.3), v(0.9, 0.5, 1.4)],
            [v(0.0, 0.0, 0.0), v(1.0, 0.0, 0.0), v(0.0, 1.0, 0.0), v(0.9, 0.9, 1e-4)],
        ];
        for c in &cells {
            let s_om: f64 = solid_angles(c).iter().sum();
            let s_th: f64 = dihedral_angles(c).iter().sum();
            assert!((s_om - (2.0 * s_th - 4.0 * PI)).abs() < 1e-11, "{s_om} vs {}", 2.0 * s_th - 4.0 * PI);
        }
        // Corner tetrahedron: right angles at (0,1), (0,2), (0,3).
        let th = dihedral_angles(&cells[1]);
        for k in 0..3 {
            assert!((th[k] - PI / 2.0).abs() < 1e-14);
        }
    }

    #[test]
    fn lens_area_equal_circles_and_limits() {
        let (r, d): (f64, f64) = (1.0, 1.2);
        let expect = 2.0 * r * r * (d / (2.0 * r)).acos() - 0.5 * d * (4.0 * r * r - d * d).sqrt();
        assert!(rel(lens_area(r, r, d), expect) < 1e-14);
        assert_eq!(lens_area(1.0, 1.0, 2.5), 0.0);
        assert!(rel(lens_area(1.0, 0.2, 0.3), PI * 0.04) < 1e-15);
    }

    #[test]
    fn power_centre_equal_weights_is_circumcentre() {
        // Corner tetrahedron: circumcentre (1/2, 1/2, 1/2).
        let p = [v(0.0, 0.0, 0.0), v(1.0, 0.0, 0.0), v(0.0, 1.0, 0.0), v(0.0, 0.0, 1.0)];
        let c = power_centre(&p, &[0.3; 4]).unwrap();
        assert!((c - v(0.5, 0.5, 0.5)).norm() < 1e-15);
        // Flat cell: none.
        let flat = [p[0], p[1], p[2], v(0.4, 0.4, 0.0)];
        assert!(power_centre(&flat, &[0.0; 4]).is_none());
    }

    #[test]
    fn power_centre_unequal_weights_equal_power() {
        // Two weighted points on the x axis: the radical plane of spheres (0, R=1) and (2, R=0.5)
        // is at x = (4 + 1 - 0.25)/4 = 1.1875. Four points, check the four powers agree.
        let p = [v(0.0, 0.0, 0.0), v(2.0, 0.0, 0.0), v(0.8, 1.7, 0.1), v(0.9, 0.6, 1.5)];
        let w = [1.0, 0.25, 0.49, 0.36];
        let c = power_centre(&p, &w).unwrap();
        assert!((c.x - 1.1875).abs() < 1e-14);
        let pow: Vec<f64> = (0..4).map(|i| (c - p[i]).norm_squared() - w[i]).collect();
        for k in 1..4 {
            assert!((pow[k] - pow[0]).abs() < 1e-13, "{pow:?}");
        }
    }

    #[test]
    fn power_centre_3_in_plane_equal_power() {
        // Equilateral triangle, equal weights: the centroid.
        let x = tilted_equilateral(2.0);
        let c = power_centre_3(&x, &[0.5; 3]).unwrap();
        assert!((c - (x[0] + x[1] + x[2]) / 3.0).norm() < 1e-14);
        // Unequal weights: equal powers and in the plane.
        let w = [1.0, 0.2, 0.6];
        let c = power_centre_3(&x, &w).unwrap();
        let n = (x[1] - x[0]).cross(&(x[2] - x[0]));
        assert!(n.dot(&(c - x[0])).abs() < 1e-13);
        let pow: Vec<f64> = (0..3).map(|i| (c - x[i]).norm_squared() - w[i]).collect();
        assert!((pow[1] - pow[0]).abs() < 1e-13 && (pow[2] - pow[0]).abs() < 1e-13, "{pow:?}");
        assert!(power_centre_3(&[x[0], x[1], (x[0] + x[1]) * 0.5], &w).is_none());
    }

    #[test]
    fn facet_angles_right_triangle() {
        let a = facet_angles(&v(0.0, 0.0, 0.0), &v(1.0, 0.0, 0.0), &v(0.0, 3f64.sqrt(), 0.0));
        assert!((a[0] - PI / 2.0).abs() < 1e-15);
        assert!((a[1] - FRAC_PI_3).abs() < 1e-15);
        assert!((a[2] - PI / 6.0).abs() < 1e-15);
    }

    /// Fluid area by scan lines: for each y, the triangle's chord minus the union of the disc
    /// chords, exactly; midpoint rule in y. Independent of the boundary-integral method.
    fn fluid_area_scanlines(p: &[[f64; 2]; 3], r: &[f64; 3], n: usize) -> f64 {
        let (ymin, ymax) = (
            p.iter().map(|q| q[1]).fold(f64::INFINITY, f64::min),
            p.iter().map(|q| q[1]).fold(f64::NEG_INFINITY, f64::max),
        );
        let h = (ymax - ymin) / n as f64;
        let mut area = 0.0;
        for i in 0..n {
            let y = ymin + (i as f64 + 0.5) * h;
            // Triangle chord [xl, xr].
            let mut xs = vec![];
            for k in 0..3 {
                let (a, b) = (p[k], p[(k + 1) % 3]);
                if (a[1] - y) * (b[1] - y) <= 0.0 && a[1] != b[1] {
                    xs.push(a[0] + (y - a[1]) / (b[1] - a[1]) * (b[0] - a[0]));
                }
            }
            if xs.len() < 2 {
                continue;
            }
            let (xl, xr) = (
                xs.iter().cloned().fold(f64::INFINITY, f64::min),
                xs.iter().cloned().fold(f64::NEG_INFINITY, f64::max),
            );
            // Disc chords clipped to [xl, xr], then their union length.
            let mut iv: Vec<(f64, f64)> = (0..3)
                .filter_map(|k| {
                    let dy = y - p[k][1];
                    let s = r[k] * r[k] - dy * dy;
                    (s > 0.0).then(|| ((p[k][0] - s.sqrt()).max(xl), (p[k][0] + s.sqrt()).min(xr)))
                })
                .filter(|(a, b)| b > a)
                .collect();
            iv.sort_by(|a, b| a.0.total_cmp(&b.0));
            let (mut covered, mut end) = (0.0, f64::NEG_INFINITY);
            for (a, b) in iv {
                let a = a.max(end);
                if b > a {
                    covered += b - a;
                    end = b;
                }
            }
            area += (xr - xl - covered) * h;
        }
        area
    }

    fn to3(p: &[[f64; 2]; 3]) -> [Vector3<f64>; 3] {
        p.map(|q| v(q[0], q[1], 0.0))
    }

    #[test]
    fn fluid_area_touching_equal_circles_hand_value() {
        // Side 2, R = 1: sqrt(3) - pi/2.
        let x = tilted_equilateral(2.0);
        assert!(rel(facet_fluid_area(&x, &[1.0; 3]), 3f64.sqrt() - PI / 2.0) < 1e-13);
        // Zero radii: the whole triangle; one wall point: one sector less.
        assert!(rel(facet_fluid_area(&x, &[0.0; 3]), 3f64.sqrt()) < 1e-13);
        assert!(rel(facet_fluid_area(&x, &[0.0, 1.0, 1.0]), 3f64.sqrt() - PI / 3.0) < 1e-13);
    }

    #[test]
    fn fluid_area_small_overlap_is_sectors_minus_half_lenses() {
        // R = 1.05 on side 2: each pair overlaps; the half-lens (angular extent acos(1/1.05)
        // = 17.8 deg < 60 deg) lies in the triangle, so A_f = A_tri - pi R^2/2 + 3 lens/2.
        let x = tilted_equilateral(2.0);
        let r = 1.05;
        let expect = 3f64.sqrt() - 0.5 * PI * r * r + 1.5 * lens_area(r, r, 2.0);
        assert!(rel(facet_fluid_area(&x, &[r; 3]), expect) < 1e-12, "{} {expect}", facet_fluid_area(&x, &[r; 3]));
    }

    #[test]
    fn fluid_area_hard_cases_against_scanlines() {
        // Unequal, overlapping, a section reaching past the opposite edge, a wall point, an
        // obtuse facet, a nearly closed facet. Scan-line error ~ n^-1.5 (square-root ends of the
        // chords): 4e5 lines give < 1e-6 relative to the triangle area.
        let cases: [([[f64; 2]; 3], [f64; 3]); 5] = [
            ([[0.0, 0.0], [2.5, 0.0], [1.1, 2.2]], [1.0, 1.2, 0.8]),
            ([[0.0, 0.0], [2.0, 0.0], [1.4, 1.3]], [1.3, 1.1, 0.5]),
            ([[0.0, 0.0], [3.0, 0.0], [0.4, 0.6]], [0.2, 2.9, 0.1]),
            ([[0.0, 0.0], [2.0, 0.0], [0.3, 1.5]], [0.0, 1.2, 0.9]),
            ([[0.0, 0.0], [2.0, 0.0], [1.0, 1.732]], [1.1, 1.1, 1.1]),
        ];
        for (p, r) in &cases {
            let x = to3(p);
            let a = facet_fluid_area(&x, r);
            let s = fluid_area_scanlines(p, r, 400_000);
            let at = triangle_area(&x);
            assert!((a - s).abs() < 1e-6 * at, "{p:?} {r:?}: {a} vs {s}");
            assert!(a >= 0.0 && a <= at);
        }
        // Fully covered: 0.
        let x = tilted_equilateral(2.0);
        assert_eq!(facet_fluid_area(&x, &[1.5; 3]), 0.0);
    }

    #[test]
    fn random_facets_are_consistent() {
        // Property test on 300 random facets (seeded): the fluid area lies in [0, A_tri] and
        // matches the scan-line area (2e4 lines: error < 1e-4 A_tri); a positive inscribed
        // radius is tangent to the three sections to 1e-9 relative; MS-P lies in (0, r_ins].
        use rand::{Rng, SeedableRng};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
        for _ in 0..300 {
            let p: [[f64; 2]; 3] = std::array::from_fn(|_| [rng.gen_range(0.0..3.0), rng.gen_range(0.0..3.0)]);
            let r: [f64; 3] = std::array::from_fn(|_| if rng.gen_bool(0.1) { 0.0 } else { rng.gen_range(0.2..1.6) });
            let x = to3(&p);
            let at = triangle_area(&x);
            if at < 0.05 {
                continue;
            }
            let a = facet_fluid_area(&x, &r);
            assert!(a >= 0.0 && a <= at);
            let sl = fluid_area_scanlines(&p, &r, 20_000);
            assert!((a - sl).abs() < 1e-4 * at, "{p:?} {r:?}: {a} vs {sl}");
            if let Some((c, rho)) = inscribed_throat_circle(&x, &r) {
                assert!(rho > 0.0 && rho.is_finite());
                for k in 0..3 {
                    assert!(rel((c - x[k]).norm(), rho + r[k]) < 1e-9, "{p:?} {r:?}");
                }
                let m = msp_throat_radius(&x, &r);
                assert!(m > 0.0 && m <= rho, "{p:?} {r:?}: {m} vs {rho}");
            } else {
                assert_eq!(msp_throat_radius(&x, &r), 0.0);
            }
        }
    }

    #[test]
    fn inscribed_radius_touching_equal_circles() {
        // (2/sqrt(3) - 1) R, the gap between three mutually touching circles.
        for rr in [1.0, 2.3e-4] {
            let x = tilted_equilateral(2.0 * rr);
            let rho = inscribed_throat_radius(&x, &[rr; 3]);
            assert!(rel(rho, (2.0 / 3f64.sqrt() - 1.0) * rr) < 1e-12, "{rho}");
        }
    }

    #[test]
    fn inscribed_radius_unequal_radii_tangency() {
        let p = [[0.0, 0.0], [2.5, 0.0], [1.1, 2.2]];
        let r = [1.0, 1.2, 0.8];
        let x = to3(&p);
        let (c, rho) = inscribed_throat_circle(&x, &r).unwrap();
        assert!(rho > 0.0);
        for k in 0..3 {
            assert!(rel((c - x[k]).norm(), rho + r[k]) < 1e-12, "k = {k}");
        }
        // Centre in the gap: inside the triangle.
        let n = (x[1] - x[0]).cross(&(x[2] - x[0]));
        for k in 0..3 {
            let (a, b) = (x[k], x[(k + 1) % 3]);
            assert!((b - a).cross(&(c - a)).dot(&n) > 0.0);
        }
        // Same in a tilted plane.
        let xt = tilted_equilateral(2.0);
        let rt = [0.9, 1.0, 0.7];
        let (c, rho) = inscribed_throat_circle(&xt, &rt).unwrap();
        for k in 0..3 {
            assert!(rel((c - xt[k]).norm(), rho + rt[k]) < 1e-12);
        }
    }

    #[test]
    fn inscribed_radius_overlap_zero_radius_and_closed() {
        // Equal overlapping circles: circumradius - R = 2/sqrt(3) - 1.05.
        let x = tilted_equilateral(2.0);
        assert!(rel(inscribed_throat_radius(&x, &[1.05; 3]), 2.0 / 3f64.sqrt() - 1.05) < 1e-12);
        // All radii 0: the circumradius 2/sqrt(3).
        assert!(rel(inscribed_throat_radius(&x, &[0.0; 3]), 2.0 / 3f64.sqrt()) < 1e-12);
        // One wall point (radius 0): tangency checked numerically.
        let r = [0.0, 1.0, 0.8];
        let (c, rho) = inscribed_throat_circle(&x, &r).unwrap();
        for k in 0..3 {
            assert!(rel((c - x[k]).norm(), rho + r[k]) < 1e-12);
        }
        // Hand value for a wall point: A=(0,0) R=0, B=(2,0) R=1, C=(0,2) R=1. By symmetry the
        // centre is (t, t) with t^2 + t^2 = rho^2 and (2-t)^2 + t^2 = (rho + 1)^2, so
        // rho = sqrt(2) t and 4 - 4t = 2 sqrt(2) t + 1, t = 3 / (4 + 2 sqrt 2).
        let xw = [v(0.0, 0.0, 0.0), v(2.0, 0.0, 0.0), v(0.0, 2.0, 0.0)];
        let t = 3.0 / (4.0 + 2.0 * 2f64.sqrt());
        assert!(rel(inscribed_throat_radius(&xw, &[0.0, 1.0, 1.0]), 2f64.sqrt() * t) < 1e-12);
        // Closed facet: no gap.
        assert_eq!(inscribed_throat_radius(&x, &[1.3; 3]), 0.0);
        // Collinear: 0.
        assert_eq!(inscribed_throat_radius(&[x[0], x[1], (x[0] + x[1]) * 0.5], &[0.1; 3]), 0.0);
    }

    /// MS-P for three touching equal spheres of radius 1, written for the symmetric case only
    /// (edge 2, facet angles pi/3) and solved by the secant method in log rho.
    fn msp_symmetric_reference() -> f64 {
        let df = |rho: f64| {
            let ri = 1.0 + rho;
            let omega = 2.0 * (1.0 / ri).asin();
            let alpha = (1.0 / ri).acos();
            let corner = (ri * ri - 1.0).sqrt() - 0.5 * rho * rho * omega - alpha;
            let a_n = 3f64.sqrt() - PI / 2.0 - 3.0 * corner;
            3.0 * rho * omega + 3.0 * (FRAC_PI_3 - 2.0 * alpha) - a_n / rho
        };
        let (mut t0, mut t1) = ((0.05f64).ln(), (0.12f64).ln());
        for _ in 0..100 {
            let (f0, f1) = (df(t0.exp()), df(t1.exp()));
            if f1 == f0 {
                break;
            }
            let t2 = t1 - f1 * (t1 - t0) / (f1 - f0);
            t0 = t1;
            t1 = t2;
        }
        t1.exp()
    }

    #[test]
    fn msp_radius_touching_equal_spheres() {
        let reference = msp_symmetric_reference();
        assert!((reference - 0.088341).abs() < 1e-5, "{reference}");
        for rr in [1.0, 2.3e-4] {
            let x = tilted_equilateral(2.0 * rr);
            let rho = msp_throat_radius(&x, &[rr; 3]);
            assert!(rel(rho, reference * rr) < 1e-9, "{rho} vs {}", reference * rr);
            assert!(rho < inscribed_throat_radius(&x, &[rr; 3]));
        }
    }

    #[test]
    fn msp_radius_positive_below_inscribed() {
        let cases: [([[f64; 2]; 3], [f64; 3]); 3] = [
            ([[0.0, 0.0], [2.5, 0.0], [1.1, 2.2]], [1.0, 1.2, 0.8]),
            ([[0.0, 0.0], [2.0, 0.0], [1.0, 1.6]], [1.02, 1.0, 0.95]),
            ([[0.0, 0.0], [2.1, 0.0], [1.0, 1.9]], [1.0, 1.0, 1.0]),
        ];
        for (p, r) in &cases {
            let x = to3(p);
            let rho = msp_throat_radius(&x, r);
            let r_max = inscribed_throat_radius(&x, r);
            assert!(rho > 0.0 && rho <= r_max, "{p:?}: {rho} vs {r_max}");
        }
        // Wall point: the inscribed radius.
        let x = tilted_equilateral(2.0);
        let r = [0.0, 1.0, 1.0];
        assert_eq!(msp_throat_radius(&x, &r), inscribed_throat_radius(&x, &r));
    }

    #[test]
    fn pfv_conductance_hand_value_and_tube() {
        // A = 2e-8 m^2, R_h = 1e-5 m, L = 1e-4 m, mu = 1e-3 Pa s:
        // 2e-8 * 1e-10 / (2 * 1e-3 * 1e-4) = 1e-11 m^3/(Pa s).
        assert!(rel(pfv_conductance(2e-8, 1e-5, 1e-4, 1e-6, 1e-3), 1e-11) < 1e-14);
        // Length floor: 1e-6 * 2 R_h (the reference) and one hydraulic diameter (the default).
        assert!(rel(pfv_conductance(2e-8, 1e-5, 0.0, 1e-6, 1e-3), 2e-8 * 1e-10 / (2.0 * 1e-3 * 2e-11)) < 1e-14);
        assert!(rel(pfv_conductance(2e-8, 1e-5, 1e-6, 1.0, 1e-3), 2e-8 * 1e-10 / (2.0 * 1e-3 * 2e-5)) < 1e-14);
        assert_eq!(pfv_conductance(0.0, 1e-5, 1e-4, 1.0, 1e-3), 0.0);
        assert!(rel(pfv_conductance_factor(2e-8, 1e-5, 1e-4, 1.0), 1e-14) < 1e-14);
        // Circular tube: A = pi r^2, R_h = V/S = (pi r^2 L)/(2 pi r L) = r/2.
        let (r, l, mu) = (3e-5, 2e-4, 1e-3);
        let rh = hydraulic_radius(PI * r * r * l, 2.0 * PI * r * l);
        assert!(rel(rh, r / 2.0) < 1e-15);
        assert!(rel(pfv_conductance(PI * r * r, rh, l, 1.0, mu), poiseuille_tube_conductance(r, l, mu)) < 1e-14);
        // Poiseuille hand value: pi (1e-4)^4 / (8 * 1e-3 * 1e-2) = pi * 1.25e-12.
        assert!(rel(poiseuille_tube_conductance(1e-4, 1e-2, 1e-3), PI * 1.25e-12) < 1e-14);
        // No solid surface or no void: no PFV conductance.
        assert_eq!(hydraulic_radius(1.0, 0.0), 0.0);
        assert_eq!(hydraulic_radius(-1.0, 2.0), 0.0);
    }

    #[test]
    fn half_pyramids_of_a_regular_double_pyramid() {
        // Facet = base of a regular tetrahedron of edge 1; the two cells' power centres are its apex
        // and the mirror image. Each half holds V_reg minus three sectors of the regular solid angle;
        // together they give the double pyramid.
        let t = regular_tet();
        let x = [t[0], t[1], t[2]];
        let (p_i, p_j) = (t[3], v(t[3].x, t[3].y, -t[3].z));
        let om = 3.0 * (1.0f64 / 3.0).acos() - PI;
        let r = 0.3;
        // The side signs: +1 towards the cell's own fourth vertex.
        let side_i = tet_volume_signed(&x[0], &x[1], &x[2], &p_i).signum();
        let (a, b) = (half_pyramid(&x, &[r; 3], &p_i, side_i), half_pyramid(&x, &[r; 3], &p_j, -side_i));
        let v_reg = 1.0 / (6.0 * 2f64.sqrt());
        assert!(rel(a.void_volume, v_reg - 3.0 * om * r.powi(3) / 3.0) < 1e-13);
        assert!(rel(a.void_volume + b.void_volume, 2.0 * v_reg - 3.0 * 2.0 * om * r.powi(3) / 3.0) < 1e-13);
        assert!(rel(a.solid_surface + b.solid_surface, 3.0 * 2.0 * om * r * r) < 1e-13);
        let rh = hydraulic_radius(a.void_volume + b.void_volume, a.solid_surface + b.solid_surface);
        assert!(rel(rh, (2.0 * v_reg - 2.0 * om * r.powi(3)) / (6.0 * om * r * r)) < 1e-13);
        // A power centre that crossed the facet (halfway down on the same side as the other cell's):
        // its half is negative, and the sum is the region between the two centres.
        let c = (t[0] + t[1] + t[2]) / 3.0;
        let half = (t[3] + c) * 0.5;
        let crossed = half_pyramid(&x, &[0.0; 3], &half, -side_i);
        let own = half_pyramid(&x, &[0.0; 3], &p_i, side_i);
        assert!(rel(own.void_volume + crossed.void_volume, 0.5 * v_reg) < 1e-13);
        assert_eq!(crossed.solid_surface, 0.0);
        let (own, crossed) = (half_pyramid(&x, &[r; 3], &p_i, side_i), half_pyramid(&x, &[r; 3], &half, -side_i));
        let om_half = solid_angle(&t[0], &t[1], &t[2], &half);
        assert!(rel(own.solid_surface + crossed.solid_surface, 3.0 * (om - om_half) * r * r) < 1e-13);
    }
    #[test]
    fn disc_intersection_areas_by_hand() {
        let v = |x: f64, y: f64| Vector2::new(x, y);
        // One disc inside the other two: its own area.
        let a = disc_intersection_area(&[v(0.0, 0.0), v(0.1, 0.0), v(0.0, 0.1)], &[0.2, 1.0, 1.0]);
        assert!((a - PI * 0.04).abs() < 1e-14, "{a}");
        // Two equal discs and a large third containing their lens: the 2-D lens.
        let a = disc_intersection_area(&[v(0.0, 0.0), v(1.0, 0.0), v(0.5, 0.0)], &[1.0, 1.0, 5.0]);
        assert!((a - lens_area(1.0, 1.0, 1.0)).abs() < 1e-13, "{a}");
        // Apart: nothing.
        assert_eq!(disc_intersection_area(&[v(0.0, 0.0), v(3.0, 0.0), v(0.0, 3.0)], &[1.0, 1.0, 1.0]), 0.0);
    }

    #[test]
    fn triple_ball_volume_matches_a_lens_and_a_grid_count() {
        let p = |x: f64, y: f64, z: f64| Vector3::new(x, y, z);
        // A huge third ball: the triple intersection is the lens of the other two.
        let v = triple_ball_volume(&[p(0.0, 0.0, 0.0), p(1.0, 0.0, 0.0), p(0.5, 0.3, 0.0)], &[1.0, 1.0, 10.0]);
        let lens = crate::dem::volume::lens_volume(1.0, 1.0, 1.0);
        assert!((v - lens).abs() < 1e-4 * lens, "{v} {lens}");
        // Three equal balls on a triangle of side 1, r = 0.7: against a midpoint-grid count.
        let h = 3f64.sqrt() / 2.0;
        let c = [p(0.0, 0.0, 0.0), p(1.0, 0.0, 0.0), p(0.5, h, 0.0)];
        let v = triple_ball_volume(&c, &[0.7; 3]);
        let n = 160;
        let (lo, hi) = ([0.0, 0.0, -0.7], [1.0, 0.9, 0.7]);
        let st: Vec<f64> = (0..3).map(|k| (hi[k] - lo[k]) / n as f64).collect();
        let mut count = 0u64;
        for i in 0..n {
            for j in 0..n {
                for k in 0..n {
                    let q = p(lo[0] + (i as f64 + 0.5) * st[0], lo[1] + (j as f64 + 0.5) * st[1], lo[2] + (k as f64 + 0.5) * st[2]);
                    count += c.iter().all(|x| (q - x).norm_squared() < 0.49) as u64;
                }
            }
        }
        let grid = count as f64 * st[0] * st[1] * st[2];
        assert!((v - grid).abs() < 0.01 * grid, "{v} {grid}");
        // No common point: 0.
        assert_eq!(triple_ball_volume(&c, &[0.55; 3]), 0.0);
    }

    #[test]
    fn lens_beyond_a_plane_by_symmetry_and_limits() {
        let lens = crate::dem::volume::lens_volume(1.0, 1.0, 1.0);
        // The plane through both centres cuts the lens in half.
        let v = lens_beyond_plane(1.0, 1.0, 0.0, 0.0, 1.0);
        assert!((v - 0.5 * lens).abs() < 1e-4 * lens, "{v} {lens}");
        // Planes at +-0.2 from the centres split the lens between them (the lens is symmetric
        // about any plane through the axis).
        let v = lens_beyond_plane(1.0, 1.0, -0.2, -0.2, 1.0) + lens_beyond_plane(1.0, 1.0, 0.2, 0.2, 1.0);
        assert!((v - lens).abs() < 1e-4 * lens, "{v} {lens}");
        // Centres on the normal (dpar = 0): the lens beyond the plane through the radical plane is
        // the smaller ball's cap there.
        let (ra, rb, d) = (1.0, 1.0, 1.0);
        let v = lens_beyond_plane(ra, rb, 0.5 * d, -0.5 * d, 0.0);
        let cap = crate::dem::volume::cap_volume(1.0, 0.5);
        assert!((v - cap).abs() < 1e-4 * cap, "{v} {cap}");
        // A plane past the lens: nothing.
        assert_eq!(lens_beyond_plane(1.0, 1.0, 0.95, 0.95, 1.0), 0.0);
    }
}
