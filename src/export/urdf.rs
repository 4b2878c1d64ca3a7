//! The walker as a URDF robot: the same body as [`super::mjcf`] (masses, centres of mass and
//! inertias of the walker's anthropometry, box feet), the same joint names, axes and order, so
//! that a joint angle is the anatomical angle of `trajectory.csv` in radians in both formats.
//!
//! URDF joints have one degree of freedom each: the hip's roll and pitch meet in a massless
//! `*_hip_roll_link`, the ankle's pitch and roll in a massless `*_ankle_pitch_link` (a mass of
//! [`MASSLESS`] kg and a matching inertia, as some loaders refuse zero).

use std::fmt::Write as _;

use crate::export::mjcf::{GYRATION, SOLE_THICKNESS, WAIST, rod_inertia};
use crate::model::joint::Side;
use crate::model::trunk::TRUNK_SHARE;
use crate::model::walker::{JointLimits, Walker};

/// What the URDF gives each joint besides its limits.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct UrdfOptions {
    /// The largest joint speed, rad/s (the gait's `max_joint_speed`).
    pub velocity: f64,
    /// The largest joint torque, N·m.
    pub effort: f64,
    /// Whether the head-arms-trunk turns on a waist yaw joint, as in [`super::mjcf::MjcfOptions`]:
    /// a `trunk` link carrying [`TRUNK_SHARE`] of it, limited to ±[`WAIST_LIMIT`] rad.
    pub waist_yaw: bool,
}

/// The waist yaw joint's limit, rad (±45°, far beyond the few degrees
/// `gait.trunk_counter_rotation` turns it: `iziman check` bounds its speed and acceleration).
pub const WAIST_LIMIT: f64 = std::f64::consts::FRAC_PI_4;

impl UrdfOptions {
    /// The gait's speed limit; an effort of twice the gravity moment of the whole body at the
    /// leg's length under `gravity` (what a hip or knee holding the walker on one bent leg needs,
    /// with reserve).
    pub fn for_walker(w: &Walker, max_joint_speed: f64, gravity: f64) -> Self {
        Self { velocity: max_joint_speed, effort: 2.0 * w.mass * gravity * w.leg_length, waist_yaw: false }
    }
}

/// The mass of a connecting link without a body of its own, kg.
pub const MASSLESS: f64 = 1e-7;

fn num(v: f64) -> String {
    crate::rundir::Num(v).to_string()
}

fn v3(v: [f64; 3]) -> String {
    format!("{} {} {}", num(v[0]), num(v[1]), num(v[2]))
}

fn inertial(x: &mut String, origin: [f64; 3], mass: f64, diag: [f64; 3]) {
    let _ = writeln!(x, "    <inertial>");
    let _ = writeln!(x, "      <origin xyz=\"{}\" rpy=\"0 0 0\"/>", v3(origin));
    let _ = writeln!(x, "      <mass value=\"{}\"/>", num(mass));
    let _ = writeln!(
        x,
        "      <inertia ixx=\"{}\" ixy=\"0\" ixz=\"0\" iyy=\"{}\" iyz=\"0\" izz=\"{}\"/>",
        num(diag[0]),
        num(diag[1]),
        num(diag[2])
    );
    let _ = writeln!(x, "    </inertial>");
}

/// A link that only connects two joints.
fn connector(x: &mut String, name: &str) {
    let _ = writeln!(x, "  <link name=\"{name}\">");
    let i = MASSLESS * 1e-3;
    inertial(x, [0.0; 3], MASSLESS, [i, i, i]);
    let _ = writeln!(x, "  </link>");
}

/// A segment hanging from its joint along −z, with a cylinder to see it by.
fn segment(x: &mut String, name: &str, length: f64, com: f64, mass: f64, gyration: f64, radius: f64) {
    let _ = writeln!(x, "  <link name=\"{name}\">");
    inertial(x, [0.0, 0.0, -com * length], mass, rod_inertia(mass, length, gyration, radius));
    let _ = writeln!(x, "    <visual>");
    let _ = writeln!(x, "      <origin xyz=\"0 0 {}\" rpy=\"0 0 0\"/>", num(-0.5 * length));
    let _ = writeln!(x, "      <geometry><cylinder radius=\"{}\" length=\"{}\"/></geometry>", num(radius), num(length));
    let _ = writeln!(x, "    </visual>");
    let _ = writeln!(x, "  </link>");
}

#[allow(clippy::too_many_arguments)]
fn joint(
    x: &mut String,
    name: &str,
    parent: &str,
    child: &str,
    at: [f64; 3],
    axis: &str,
    limit: [f64; 2],
    o: &UrdfOptions,
) {
    let _ = writeln!(x, "  <joint name=\"{name}\" type=\"revolute\">");
    let _ = writeln!(x, "    <parent link=\"{parent}\"/>");
    let _ = writeln!(x, "    <child link=\"{child}\"/>");
    let _ = writeln!(x, "    <origin xyz=\"{}\" rpy=\"0 0 0\"/>", v3(at));
    let _ = writeln!(x, "    <axis xyz=\"{axis}\"/>");
    let _ = writeln!(
        x,
        "    <limit lower=\"{}\" upper=\"{}\" velocity=\"{}\" effort=\"{}\"/>",
        num(limit[0]),
        num(limit[1]),
        num(o.velocity),
        num(o.effort)
    );
    let _ = writeln!(x, "  </joint>");
}

/// The URDF document of walker `w`.
pub fn urdf(w: &Walker, o: &UrdfOptions) -> String {
    let (m, c, g) = (&w.segment_mass, &w.com_fractions, GYRATION);
    let mut x = String::new();
    let _ = writeln!(x, "<?xml version=\"1.0\"?>");
    let _ = writeln!(x, "<robot name=\"iziman-walker\">");
    // MuJoCo's extension (other readers skip it): keep the root link a body of its own, with its
    // mass, instead of fusing it into the world.
    let _ = writeln!(x, "  <mujoco><compiler fusestatic=\"false\" discardvisual=\"false\"/></mujoco>");
    let r_trunk = 0.5 * w.inter_hip;
    let share = if o.waist_yaw { 1.0 - TRUNK_SHARE } else { 1.0 };
    let hat = |x: &mut String, share: f64| {
        inertial(x, [0.0, 0.0, c.hat * w.hat], share * m.hat, rod_inertia(share * m.hat, w.hat, g.hat, r_trunk));
    };
    let _ = writeln!(x, "  <link name=\"pelvis\">");
    hat(&mut x, share);
    if o.waist_yaw {
        let _ = writeln!(x, "  </link>");
        joint(&mut x, WAIST, "pelvis", "trunk", [0.0; 3], "0 0 1", [-WAIST_LIMIT, WAIST_LIMIT], o);
        let _ = writeln!(x, "  <link name=\"trunk\">");
        hat(&mut x, TRUNK_SHARE);
    }
    let _ = writeln!(x, "    <visual>");
    let _ = writeln!(x, "      <origin xyz=\"0 0 {}\" rpy=\"0 0 0\"/>", num(0.5 * w.hat));
    let _ = writeln!(
        x,
        "      <geometry><cylinder radius=\"{}\" length=\"{}\"/></geometry>",
        num(0.5 * r_trunk),
        num(w.hat)
    );
    let _ = writeln!(x, "    </visual>");
    let _ = writeln!(x, "  </link>");
    for side in Side::BOTH {
        leg(&mut x, w, o, side);
    }
    let _ = writeln!(x, "</robot>");
    x
}

fn leg(x: &mut String, w: &Walker, o: &UrdfOptions, side: Side) {
    let (m, c, g) = (&w.segment_mass, &w.com_fractions, GYRATION);
    let p = &side.name()[..1];
    let radius = 0.25 * w.foot_breadth;
    let roll_axis = if side == Side::Left { "1 0 0" } else { "-1 0 0" };
    let JointLimits { hip_pitch, hip_roll, knee_pitch, ankle_pitch, ankle_roll } = w.limits;
    let (hip_link, thigh, shank, ankle_link, foot) = (
        format!("{p}_hip_roll_link"),
        format!("{p}_thigh"),
        format!("{p}_shank"),
        format!("{p}_ankle_pitch_link"),
        format!("{p}_foot"),
    );
    let hip = [0.0, side.sign() * 0.5 * w.inter_hip, 0.0];
    joint(x, &format!("{p}_hip_roll"), "pelvis", &hip_link, hip, roll_axis, hip_roll, o);
    connector(x, &hip_link);
    joint(x, &format!("{p}_hip_pitch"), &hip_link, &thigh, [0.0; 3], "0 -1 0", hip_pitch, o);
    segment(x, &thigh, w.thigh, c.thigh, m.thigh, g.thigh, radius);
    joint(x, &format!("{p}_knee_pitch"), &thigh, &shank, [0.0, 0.0, -w.thigh], "0 1 0", knee_pitch, o);
    segment(x, &shank, w.shank, c.shank, m.shank, g.shank, 0.8 * radius);
    joint(x, &format!("{p}_ankle_pitch"), &shank, &ankle_link, [0.0, 0.0, -w.shank], "0 -1 0", ankle_pitch, o);
    connector(x, &ankle_link);
    joint(x, &format!("{p}_ankle_roll"), &ankle_link, &foot, [0.0; 3], roll_axis, ankle_roll, o);
    // The foot: inertia at the centroid of ankle, heel and toe; a box whose underside is the sole.
    let (heel, toe, ah) = (w.ankle_to_heel(), w.ankle_to_toe(), w.ankle_height);
    let mf = m.foot;
    let t = w.foot_length * g.foot;
    let _ = writeln!(x, "  <link name=\"{foot}\">");
    inertial(x, [(heel + toe) / 3.0, 0.0, -2.0 * ah / 3.0], mf, [mf * (0.3 * t).powi(2), mf * t * t, mf * t * t]);
    let thick = SOLE_THICKNESS * ah;
    let centre = [0.5 * (heel + toe), 0.0, -ah + 0.5 * thick];
    let size = [w.foot_length, w.foot_breadth, thick];
    for what in ["visual", "collision"] {
        let _ = writeln!(x, "    <{what}>");
        let _ = writeln!(x, "      <origin xyz=\"{}\" rpy=\"0 0 0\"/>", v3(centre));
        let _ = writeln!(x, "      <geometry><box size=\"{}\"/></geometry>", v3(size));
        let _ = writeln!(x, "    </{what}>");
    }
    let _ = writeln!(x, "  </link>");
}
