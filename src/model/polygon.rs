//! The support polygon: sole rectangles, their convex hull in double support, its centroid and
//! the signed stability margin (paper section 4.3; GAIT.md "static stability"). Pure functions on
//! fixed-size arrays: no allocation, so the PSO's inner loop can call them freely.

use crate::model::joint::Vec3;

/// A 2D point on the ground plane, `[x, y]`.
pub type P2 = [f64; 2];

/// A convex polygon of at most eight vertices, counter-clockwise.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Polygon {
    n: usize,
    v: [P2; 8],
}

fn cross(o: P2, a: P2, b: P2) -> f64 {
    (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0])
}

impl Polygon {
    /// The vertices, counter-clockwise.
    pub fn vertices(&self) -> &[P2] {
        &self.v[..self.n]
    }

    /// Convex hull of up to eight points (Andrew's monotone chain), counter-clockwise, without
    /// collinear vertices.
    pub fn hull(points: &[P2]) -> Polygon {
        assert!(points.len() <= 8 && !points.is_empty(), "hull takes 1 to 8 points");
        let mut p = [[0.0; 2]; 8];
        p[..points.len()].copy_from_slice(points);
        let pts = &mut p[..points.len()];
        pts.sort_by(|a, b| a[0].total_cmp(&b[0]).then(a[1].total_cmp(&b[1])));
        let mut h = [[0.0; 2]; 17];
        let mut k = 0;
        for &q in pts.iter() {
            while k >= 2 && cross(h[k - 2], h[k - 1], q) <= 0.0 {
                k -= 1;
            }
            h[k] = q;
            k += 1;
        }
        let lower = k + 1;
        for &q in pts.iter().rev().skip(1) {
            while k >= lower && cross(h[k - 2], h[k - 1], q) <= 0.0 {
                k -= 1;
            }
            h[k] = q;
            k += 1;
        }
        let n = if points.len() == 1 { 1 } else { k - 1 };
        let mut v = [[0.0; 2]; 8];
        v[..n].copy_from_slice(&h[..n]);
        Polygon { n, v }
    }

    /// Area centroid (the "centre of gravity" of eq. 14's polygon).
    pub fn centroid(&self) -> P2 {
        let v = self.vertices();
        let (mut a, mut cx, mut cy) = (0.0, 0.0, 0.0);
        for i in 0..v.len() {
            let (p, q) = (v[i], v[(i + 1) % v.len()]);
            let c = p[0] * q[1] - q[0] * p[1];
            a += c;
            cx += (p[0] + q[0]) * c;
            cy += (p[1] + q[1]) * c;
        }
        if a.abs() < 1e-300 {
            let n = v.len() as f64;
            return [v.iter().map(|p| p[0]).sum::<f64>() / n, v.iter().map(|p| p[1]).sum::<f64>() / n];
        }
        [cx / (3.0 * a), cy / (3.0 * a)]
    }

    /// Signed distance from `p` to the boundary: positive inside, negative outside.
    pub fn margin(&self, p: P2) -> f64 {
        let v = self.vertices();
        let mut inside = f64::INFINITY;
        let mut all_inside = true;
        let mut outside = f64::INFINITY;
        for i in 0..v.len() {
            let (a, b) = (v[i], v[(i + 1) % v.len()]);
            let e = [b[0] - a[0], b[1] - a[1]];
            let len = (e[0] * e[0] + e[1] * e[1]).sqrt();
            let s = cross(a, b, p) / len;
            if s < 0.0 {
                all_inside = false;
            }
            inside = inside.min(s);
            outside = outside.min(segment_distance(p, a, b));
        }
        if all_inside { inside } else { -outside }
    }
}

/// Euclidean distance from `p` to the segment `ab`.
pub fn segment_distance(p: P2, a: P2, b: P2) -> f64 {
    let e = [b[0] - a[0], b[1] - a[1]];
    let l2 = e[0] * e[0] + e[1] * e[1];
    let t = if l2 > 0.0 { (((p[0] - a[0]) * e[0] + (p[1] - a[1]) * e[1]) / l2).clamp(0.0, 1.0) } else { 0.0 };
    let d = [p[0] - a[0] - t * e[0], p[1] - a[1] - t * e[1]];
    (d[0] * d[0] + d[1] * d[1]).sqrt()
}

/// The four ground corners of a sole: the rectangle of length `|toe − heel|` and breadth
/// `breadth` centred on the heel-toe line.
pub fn sole_corners(heel: &Vec3, toe: &Vec3, breadth: f64) -> [P2; 4] {
    let d = [toe.x - heel.x, toe.y - heel.y];
    let len = (d[0] * d[0] + d[1] * d[1]).sqrt();
    let n = if len > 0.0 { [-d[1] / len * 0.5 * breadth, d[0] / len * 0.5 * breadth] } else { [0.0, 0.5 * breadth] };
    [
        [heel.x - n[0], heel.y - n[1]],
        [toe.x - n[0], toe.y - n[1]],
        [toe.x + n[0], toe.y + n[1]],
        [heel.x + n[0], heel.y + n[1]],
    ]
}

/// Below this height a sole point is on the ground, m (GAIT.md's tolerance).
pub const CONTACT_TOL: f64 = 1e-6;

/// The ground contact of a supporting sole whose heel and toe are `heel` and `toe`: the whole
/// sole when both ends are on the ground, the edge across the heel or across the toe when only
/// that end is (a foot rolling over heel or toe), and the sole's footprint otherwise. An edge is
/// given as its two corners, each twice, so that it fits where a sole's four corners go.
pub fn contact_corners(heel: &Vec3, toe: &Vec3, breadth: f64) -> [P2; 4] {
    let c = sole_corners(heel, toe, breadth);
    match (heel.z.abs() <= CONTACT_TOL, toe.z.abs() <= CONTACT_TOL) {
        (true, false) => [c[0], c[0], c[3], c[3]],
        (false, true) => [c[1], c[1], c[2], c[2]],
        _ => c,
    }
}

/// The support polygon of one sole or of two (their convex hull).
pub fn support_polygon(soles: &[[P2; 4]]) -> Polygon {
    let mut pts = [[0.0; 2]; 8];
    let mut n = 0;
    for s in soles {
        for c in s {
            pts[n] = *c;
            n += 1;
        }
    }
    Polygon::hull(&pts[..n])
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    /// Brute force: point-in-polygon by ray casting, distance by dense boundary sampling.
    fn brute_margin(poly: &Polygon, p: P2) -> f64 {
        let v = poly.vertices();
        let mut inside = false;
        let mut best = f64::INFINITY;
        for i in 0..v.len() {
            let (a, b) = (v[i], v[(i + 1) % v.len()]);
            if (a[1] > p[1]) != (b[1] > p[1]) && p[0] < (b[0] - a[0]) * (p[1] - a[1]) / (b[1] - a[1]) + a[0] {
                inside = !inside;
            }
            for k in 0..=4000 {
                let t = k as f64 / 4000.0;
                let q = [a[0] + t * (b[0] - a[0]), a[1] + t * (b[1] - a[1])];
                best = best.min(((q[0] - p[0]).powi(2) + (q[1] - p[1]).powi(2)).sqrt());
            }
        }
        if inside { best } else { -best }
    }

    fn sole(x: f64, y: f64, yaw: f64) -> [P2; 4] {
        let heel = Vec3::new(x, y, 0.0);
        let toe = heel + Vec3::new(0.06 * yaw.cos(), 0.06 * yaw.sin(), 0.0);
        sole_corners(&heel, &toe, 0.022)
    }

    proptest! {
        #[test]
        fn margin_matches_brute_force(
            x1 in -0.1f64..0.1, y1 in -0.1f64..0.1, yaw1 in -0.5f64..0.5,
            x2 in -0.1f64..0.1, y2 in -0.1f64..0.1, yaw2 in -0.5f64..0.5,
            px in -0.15f64..0.2, py in -0.15f64..0.15, two in any::<bool>(),
        ) {
            let soles = if two { vec![sole(x1, y1, yaw1), sole(x2, y2, yaw2)] } else { vec![sole(x1, y1, yaw1)] };
            let poly = support_polygon(&soles);
            let m = poly.margin([px, py]);
            let b = brute_margin(&poly, [px, py]);
            // Boundary sampling is fine to ~3e-5 m; the sign must agree away from the boundary.
            prop_assert!((m - b).abs() < 5e-5, "margin {m} brute {b}");
            // Every sole corner lies in the hull.
            for s in &soles {
                for c in s {
                    prop_assert!(poly.margin(*c) > -1e-12);
                }
            }
        }
    }

    #[test]
    fn rectangle_margin_and_centroid() {
        let heel = Vec3::new(0.0, 0.0, 0.0);
        let toe = Vec3::new(0.06, 0.0, 0.0);
        let poly = support_polygon(&[sole_corners(&heel, &toe, 0.022)]);
        assert_eq!(poly.vertices().len(), 4);
        let c = poly.centroid();
        assert!((c[0] - 0.03).abs() < 1e-12 && c[1].abs() < 1e-12);
        assert!((poly.margin(c) - 0.011).abs() < 1e-12);
        assert!((poly.margin([0.03, 0.02]) + 0.009).abs() < 1e-12);
        assert!((poly.margin([-0.003, 0.015]) + 0.005).abs() < 1e-12);
    }
}
