//! The cart-table model of dynamic stability: the walker's mass concentrated at its COM, moving
//! on a table of height `z`; the zero-moment point on the ground is
//! `p = c_xy − (c_z / g) · c̈_xy` (Kajita et al., 2003), with the COM acceleration taken from the
//! trajectory's own timing by the second difference of three consecutive frames.
//!
//! Used by the `zmp` stability agent (on candidates), by `iziman check` (on a `zmp` run) and by
//! `iziman zmp` (which of the static gaits it accepts, at which speeds).

use crate::model::joint::Vec3;

/// The zero-moment point of the COM `c`, given the COM one and two frames earlier, `dt` apart.
pub fn zmp(c: &Vec3, prev: &Vec3, prev2: &Vec3, dt: f64, g: f64) -> [f64; 2] {
    let a = (c - 2.0 * prev + prev2) / (dt * dt);
    [c.x - c.z / g * a.x, c.y - c.z / g * a.y]
}

/// The ZMP of every frame of a COM trajectory sampled every `dt`; the walker stands still before
/// the first frame (so the first frame's ZMP is its COM projection).
pub fn trajectory(coms: &[Vec3], dt: f64, g: f64) -> Vec<[f64; 2]> {
    (0..coms.len())
        .map(|n| {
            let p1 = if n >= 1 { coms[n - 1] } else { coms[0] };
            let p2 = if n >= 2 { coms[n - 2] } else { p1 };
            zmp(&coms[n], &p1, &p2, dt, g)
        })
        .collect()
}

/// The ZMP of every frame of a written walk, as the gait contract defines it: the COM
/// acceleration by the central difference of the COM over `dt`, and the standing walker at rest in
/// the first and the last frame (their ZMP is their COM projection).
pub fn central(coms: &[Vec3], dt: f64, g: f64) -> Vec<[f64; 2]> {
    let n = coms.len();
    (0..n)
        .map(|k| {
            let c = &coms[k];
            if k == 0 || k + 1 == n {
                return [c.x, c.y];
            }
            let a = (coms[k + 1] - 2.0 * c + coms[k - 1]) / (dt * dt);
            [c.x - c.z / g * a.x, c.y - c.z / g * a.y]
        })
        .collect()
}

/// The multi-body ZMP of the middle of three frames `dt` apart — every segment's mass at its
/// centre, each with its own acceleration (central differences), rotational inertia neglected —
/// and the cart-table ZMP of the same three frames' whole-body COM, for comparison.
pub fn multibody(
    before: &[(f64, Vec3); 7],
    now: &[(f64, Vec3); 7],
    after: &[(f64, Vec3); 7],
    dt: f64,
    g: f64,
) -> ([f64; 2], [f64; 2]) {
    let (mut num, mut den, mut mass) = ([0.0; 2], 0.0, 0.0);
    let mut c = [Vec3::zeros(); 3];
    for i in 0..7 {
        let (m, x) = now[i];
        let a = (after[i].1 - 2.0 * x + before[i].1) / (dt * dt);
        num[0] += m * (x.x * (a.z + g) - x.z * a.x);
        num[1] += m * (x.y * (a.z + g) - x.z * a.y);
        den += m * (a.z + g);
        mass += m;
        c[0] += before[i].1 * m;
        c[1] += x * m;
        c[2] += after[i].1 * m;
    }
    let [c0, c1, c2] = c.map(|v| v / mass);
    let a = (c2 - 2.0 * c1 + c0) / (dt * dt);
    ([num[0] / den, num[1] / den], [c1.x - c1.z / g * a.x, c1.y - c1.z / g * a.y])
}

/// Standard gravity, m/s²: the contract's `g` for the ZMP columns.
pub const G: f64 = 9.81;

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_still_or_uniformly_moving_com_has_its_zmp_below_it() {
        let c = [Vec3::new(0.1, 0.0, 0.2), Vec3::new(0.2, 0.01, 0.2), Vec3::new(0.3, 0.02, 0.2)];
        let p = zmp(&c[2], &c[1], &c[0], 0.02, 9.81);
        assert!((p[0] - 0.3).abs() < 1e-9 && (p[1] - 0.02).abs() < 1e-9);
    }

    #[test]
    fn accelerating_forward_puts_the_zmp_behind_the_com() {
        // x = 0, 0, 0.001: acceleration 0.001 / 0.01² = 10 m/s²; z / g · a = 0.2 / 9.81 · 10.
        let c = [Vec3::new(0.0, 0.0, 0.2), Vec3::new(0.0, 0.0, 0.2), Vec3::new(0.001, 0.0, 0.2)];
        let p = zmp(&c[2], &c[1], &c[0], 0.01, 9.81);
        assert!((p[0] - (0.001 - 0.2 / 9.81 * 10.0)).abs() < 1e-12);
    }

    #[test]
    fn halving_the_frame_period_quadruples_the_zmp_offset() {
        let c: Vec<Vec3> = (0..6).map(|i| Vec3::new(0.001 * (i * i) as f64, 0.0, 0.2)).collect();
        let slow = trajectory(&c, 0.02, 9.81);
        let fast = trajectory(&c, 0.01, 9.81);
        for n in 2..6 {
            let (ds, df) = (c[n].x - slow[n][0], c[n].x - fast[n][0]);
            assert!((df - 4.0 * ds).abs() < 1e-12);
        }
    }
}
