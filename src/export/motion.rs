//! The planned motion in the MJCF model's coordinates: per frame the `qpos` of the floating base
//! (pelvis position, upright orientation), of the waist when the trunk turns
//! ([`super::mjcf::WAIST`]) and of the ten joints in [`super::mjcf::JOINTS`] order, in radians.

use crate::rundir::{HEEL, L, R, Row, TOE};

/// Entries of one `qpos`: 3 position and 4 quaternion of the base, then the ten joints.
pub const NQ: usize = 17;

/// The `qpos` of one written frame. The pelvis is level and the trunk upright (the plan's own
/// assumption), so the base orientation is the identity.
pub fn qpos(r: &Row) -> [f64; NQ] {
    let mut q = [0.0; NQ];
    q[..3].copy_from_slice(&[r.p[0].x, r.p[0].y, r.p[0].z]);
    q[3] = 1.0;
    for (leg, base) in [(0, 7), (5, 12)] {
        // CSV per leg: hip pitch, hip roll, knee, ankle pitch, ankle roll; the model: hip roll first.
        let a = &r.angles[leg..leg + 5];
        let joints = [a[1], a[0], a[2], a[3], a[4]];
        for (k, v) in joints.iter().enumerate() {
            q[base + k] = v.to_radians();
        }
    }
    q
}

/// Whether the walk turns its trunk (`trajectory.csv`'s `trunk_yaw`, `gait.trunk_counter_rotation`):
/// its models then have a waist yaw joint.
pub fn turns_trunk(rows: &[Row]) -> bool {
    rows.iter().any(|r| r.trunk_yaw != 0.0)
}

/// The `qpos` of one written frame in a model with a waist yaw joint (`waist`) or without: the
/// base, then the waist's angle, then the ten joints.
pub fn qpos_of(r: &Row, waist: bool) -> Vec<f64> {
    let mut q = qpos(r).to_vec();
    if waist {
        q.insert(7, r.trunk_yaw.to_radians());
    }
    q
}

/// The names of a model's joints after its floating base, in `qpos` order.
pub fn joint_names(waist: bool) -> Vec<&'static str> {
    waist.then_some(super::mjcf::WAIST).into_iter().chain(super::mjcf::JOINTS).collect()
}

/// Which soles support in a written frame: `[left, right]`.
pub fn supports(r: &Row) -> [bool; 2] {
    match r.support.as_str() {
        "left" => [true, false],
        "right" => [false, true],
        _ => [true, true],
    }
}

/// Heel and toe of each leg as written, `[left heel, left toe, right heel, right toe]`.
pub fn sole_points(r: &Row) -> [[f64; 3]; 4] {
    let p = |i: usize| [r.p[i].x, r.p[i].y, r.p[i].z];
    [p(L + HEEL), p(L + TOE), p(R + HEEL), p(R + TOE)]
}
