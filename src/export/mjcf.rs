//! The walker as a MuJoCo model (MJCF): a floating pelvis carrying the head-arms-trunk, and per
//! leg a thigh, a shank and a box foot, with the segment masses, centres of mass and inertias of
//! the walker's anthropometry and the joints in the kinematic chain's order (hip roll → hip pitch
//! → knee → ankle pitch → ankle roll).
//!
//! The joint axes are chosen so that each MuJoCo joint angle *is* the anatomical angle of
//! `trajectory.csv` (in radians): a planned pose maps onto `qpos` without any sign table, and the
//! model's forward kinematics reproduce `model::kinematics::leg_forward` exactly.

use std::fmt::Write as _;

use crate::model::joint::{Joint, JointId, Side};
use crate::model::trunk::TRUNK_SHARE;
use crate::model::walker::Walker;

/// Radii of gyration about each segment's centre of mass, as fractions of its length (Winter,
/// *Biomechanics and Motor Control of Human Movement*, table 4.1).
pub const GYRATION: Gyration = Gyration { hat: 0.496, thigh: 0.323, shank: 0.302, foot: 0.475 };

/// Radii of gyration, fractions of the segment length.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Gyration {
    /// Head, arms and trunk, about its COM.
    pub hat: f64,
    /// Thigh.
    pub thigh: f64,
    /// Shank.
    pub shank: f64,
    /// Foot.
    pub foot: f64,
}

/// What the model is simulated with, besides the body.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MjcfOptions {
    /// Sliding friction coefficient of the soles on the floor.
    pub friction: f64,
    /// Every segment's mass is multiplied by this (robustness: the plant the planner did not know).
    pub mass_scale: f64,
    /// Integration timestep, s.
    pub timestep: f64,
    /// Position-servo stiffness of every joint, N·m/rad.
    pub kp: f64,
    /// Joint damping, N·m·s/rad (integrated implicitly, so a light foot stays stable).
    pub kd: f64,
    /// Whether the head-arms-trunk turns on a waist yaw joint (`waist_yaw`, the first joint after
    /// the floating base) carrying [`TRUNK_SHARE`] of its mass and inertia, for a walk whose trunk
    /// counter-rotates (`trajectory.csv`'s `trunk_yaw`); without it the trunk is the pelvis's.
    pub waist_yaw: bool,
    /// Gravity, m/s², pulling along −z: the walk's own (`stability.gravity_m_s2`, 9.81 by default).
    pub gravity: f64,
}

/// The waist yaw joint's name ([`MjcfOptions::waist_yaw`]).
pub const WAIST: &str = "waist_yaw";

impl MjcfOptions {
    /// Friction 1, true masses, gravity `gravity`, and what scales with the body by dynamic
    /// similarity: a timestep ∝ √(h/g) (1 ms at 1.75 m and 9.81 m/s²), servo stiffness ∝ M·g·L
    /// (six times the leg's gravity moment) and damping ∝ stiffness · √(L/g).
    pub fn for_walker(w: &Walker, gravity: f64) -> Self {
        let kp = 6.0 * w.mass * gravity * w.leg_length;
        Self {
            friction: 1.0,
            mass_scale: 1.0,
            timestep: 0.001 * (w.height / 1.75 * (crate::model::zmp::G / gravity)).sqrt(),
            kp,
            kd: 0.1 * kp * (w.leg_length / gravity).sqrt(),
            waist_yaw: false,
            gravity,
        }
    }
}

/// The names of the ten joints, in `qpos` order after the floating base (left leg first, each
/// leg hip roll, hip pitch, knee, ankle pitch, ankle roll): the names `trajectory.csv` uses.
pub use crate::model::joint::DOF_NAMES as JOINTS;

/// The sole's thickness, as a fraction of the ankle height (the sole's underside is where the
/// plan puts it; the box grows up from there).
pub(crate) const SOLE_THICKNESS: f64 = 0.5;

fn num(v: f64) -> String {
    crate::rundir::Num(v).to_string()
}

fn v3(v: [f64; 3]) -> String {
    format!("{} {} {}", num(v[0]), num(v[1]), num(v[2]))
}

/// Diagonal inertia of a segment of mass `m` and length `l` along z, radius of gyration `k · l`
/// about its transverse axes and `radius` about its long axis.
pub(crate) fn rod_inertia(m: f64, l: f64, k: f64, radius: f64) -> [f64; 3] {
    let t = m * (k * l).powi(2);
    [t, t, (0.5 * m * radius * radius).max(1e-6 * t)]
}

/// The MJCF document of walker `w`.
pub fn mjcf(w: &Walker, o: &MjcfOptions) -> String {
    let m = &w.segment_mass;
    let c = &w.com_fractions;
    let g = GYRATION;
    let s = o.mass_scale;
    let h = w.height;
    // Contact time constant scaled with the body (2 ms at 1.75 m), never below two timesteps: a
    // stiff floor. A soft one (20 ms was tried) lets a loaded sole creep: the planned walk's
    // stance foot slipped 13 % of its length and its pelvis ended 5 % of h off, against 1.6 % and
    // 0.6 % with this one (docs/PHYSICS.md).
    let timeconst = (0.002 * (h / 1.75).sqrt()).max(2.0 * o.timestep);
    let mut x = String::new();
    let _ = writeln!(x, "<mujoco model=\"iziman-walker\">");
    let _ = writeln!(x, "  <compiler angle=\"radian\" autolimits=\"true\"/>");
    // Elliptic friction cones with frictional impedance 100 × the normal one (as MuJoCo Menagerie's
    // legged robots set it): at the default ratio of 1 MuJoCo's soft friction lets a loaded sole
    // creep below its friction limit, here 1.1 % of the foot length per single support, 0.6 %
    // with these (docs/PHYSICS.md).
    let _ = writeln!(
        x,
        "  <option timestep=\"{}\" gravity=\"0 0 {}\" integrator=\"implicitfast\" cone=\"elliptic\" impratio=\"100\"/>",
        num(o.timestep),
        num(-o.gravity)
    );
    let _ = writeln!(x, "  <default>");
    let _ = writeln!(x, "    <joint damping=\"{}\" armature=\"{}\"/>", num(o.kd), num(1e-5 * w.mass * h * h));
    let _ = writeln!(x, "    <position kp=\"{}\"/>", num(o.kp));
    let _ = writeln!(
        x,
        "    <geom contype=\"0\" conaffinity=\"0\" solref=\"{} 1\" friction=\"{} 0.005 0.0001\"/>",
        num(timeconst),
        num(o.friction)
    );
    let _ = writeln!(x, "  </default>");
    let _ = writeln!(x, "  <worldbody>");
    let _ = writeln!(
        x,
        "    <geom name=\"floor\" type=\"plane\" size=\"{0} {0} 0.1\" contype=\"1\" conaffinity=\"1\"/>",
        num(50.0 * h)
    );
    let hat_com = c.hat * w.hat;
    let r_trunk = 0.5 * w.inter_hip;
    let _ = writeln!(x, "    <body name=\"pelvis\" pos=\"0 0 {}\">", num(w.leg_length));
    let _ = writeln!(x, "      <freejoint name=\"base\"/>");
    // The HAT: all of it on the pelvis, or with a waist yaw joint all but a sliver (MuJoCo needs a
    // mass on every moving body) on a trunk body turning about the vertical through the pelvis,
    // both parts' centres of mass where the whole HAT's is.
    let hat = |x: &mut String, indent: &str, share: f64| {
        let _ = writeln!(
            x,
            "{indent}<inertial pos=\"0 0 {}\" mass=\"{}\" diaginertia=\"{}\"/>",
            num(hat_com),
            num(share * m.hat * s),
            v3(rod_inertia(share * m.hat * s, w.hat, g.hat, r_trunk))
        );
    };
    let geom = format!(
        "<geom name=\"hat\" type=\"capsule\" fromto=\"0 0 0 0 0 {}\" size=\"{}\" mass=\"0\"/>",
        num(w.hat),
        num(0.5 * r_trunk)
    );
    if o.waist_yaw {
        hat(&mut x, "      ", 1.0 - TRUNK_SHARE);
        let _ = writeln!(x, "      <site name=\"pelvis\" pos=\"0 0 0\" size=\"{}\"/>", num(0.01 * h));
        let _ = writeln!(x, "      <body name=\"trunk\" pos=\"0 0 0\">");
        let _ = writeln!(x, "        <joint name=\"{WAIST}\" axis=\"0 0 1\"/>");
        hat(&mut x, "        ", TRUNK_SHARE);
        let _ = writeln!(x, "        {geom}");
        let _ = writeln!(x, "      </body>");
    } else {
        hat(&mut x, "      ", 1.0);
        let _ = writeln!(x, "      <site name=\"pelvis\" pos=\"0 0 0\" size=\"{}\"/>", num(0.01 * h));
        let _ = writeln!(x, "      {geom}");
    }
    for side in Side::BOTH {
        leg(&mut x, w, o, side);
    }
    let _ = writeln!(x, "    </body>");
    let _ = writeln!(x, "  </worldbody>");
    let _ = writeln!(x, "  <actuator>");
    if o.waist_yaw {
        let _ = writeln!(x, "    <position name=\"{WAIST}\" joint=\"{WAIST}\"/>");
    }
    for j in JOINTS {
        let _ = writeln!(x, "    <position name=\"{j}\" joint=\"{j}\"/>");
    }
    let _ = writeln!(x, "  </actuator>");
    let _ = writeln!(x, "</mujoco>");
    x
}

/// A leg segment hanging from its joint along −z: its mass at its COM fraction, its inertia, and
/// a capsule to see it by.
struct Rod {
    length: f64,
    com: f64,
    mass: f64,
    gyration: f64,
    radius: f64,
}

fn rod(x: &mut String, indent: &str, r: Rod) {
    let inertia = rod_inertia(r.mass, r.length, r.gyration, r.radius);
    let (com, mass, inertia) = (num(-r.com * r.length), num(r.mass), v3(inertia));
    let _ = writeln!(x, "{indent}<inertial pos=\"0 0 {com}\" mass=\"{mass}\" diaginertia=\"{inertia}\"/>");
    let (end, size) = (num(-r.length), num(r.radius));
    let _ = writeln!(x, "{indent}<geom type=\"capsule\" fromto=\"0 0 0 0 0 {end}\" size=\"{size}\" mass=\"0\"/>");
}

/// One leg, as the pelvis's child bodies.
fn leg(x: &mut String, w: &Walker, o: &MjcfOptions, side: Side) {
    let (m, c, g, s) = (&w.segment_mass, &w.com_fractions, GYRATION, o.mass_scale);
    let p = &side.name()[..1];
    let sg = side.sign();
    let radius = 0.25 * w.foot_breadth;
    let name = |j: Joint, what: &str| format!("{}_{what}", JointId::new(side, j).name());
    // Abduction swings the leg away from the other: about +x on the left, −x on the right, so the
    // joint angle is the anatomical one on both sides.
    let roll_axis = if side == Side::Left { "1 0 0" } else { "-1 0 0" };
    let _ = writeln!(x, "      <body name=\"{p}_thigh\" pos=\"0 {} 0\">", num(sg * 0.5 * w.inter_hip));
    let _ = writeln!(x, "        <joint name=\"{}\" axis=\"{roll_axis}\"/>", name(Joint::Hip, "roll"));
    // Flexion swings the thigh forward: a rotation about −y.
    let _ = writeln!(x, "        <joint name=\"{}\" axis=\"0 -1 0\"/>", name(Joint::Hip, "pitch"));
    rod(x, "        ", Rod { length: w.thigh, com: c.thigh, mass: m.thigh * s, gyration: g.thigh, radius });
    let _ = writeln!(x, "        <body name=\"{p}_shank\" pos=\"0 0 {}\">", num(-w.thigh));
    // Knee flexion folds the shank backward: a rotation about +y.
    let _ = writeln!(x, "          <joint name=\"{}\" axis=\"0 1 0\"/>", name(Joint::Knee, "pitch"));
    let shank = Rod { length: w.shank, com: c.shank, mass: m.shank * s, gyration: g.shank, radius: 0.8 * radius };
    rod(x, "          ", shank);
    let _ = writeln!(x, "          <body name=\"{p}_foot\" pos=\"0 0 {}\">", num(-w.shank));
    // Dorsiflexion lifts the toes: about −y; eversion turns the sole outward: about ±x as the hip.
    let _ = writeln!(x, "            <joint name=\"{}\" axis=\"0 -1 0\"/>", name(Joint::Ankle, "pitch"));
    let _ = writeln!(x, "            <joint name=\"{}\" axis=\"{roll_axis}\"/>", name(Joint::Ankle, "roll"));
    foot(x, w, o, p);
    let _ = writeln!(x, "          </body>");
    let _ = writeln!(x, "        </body>");
    let _ = writeln!(x, "      </body>");
}

/// A foot: its inertia at the centroid of ankle, heel and toe (as the planner's COM sum), a box
/// whose underside is the planned sole, and sites at the heel and the toe.
fn foot(x: &mut String, w: &Walker, o: &MjcfOptions, p: &str) {
    let (heel, toe, ah) = (w.ankle_to_heel(), w.ankle_to_toe(), w.ankle_height);
    let mf = w.segment_mass.foot * o.mass_scale;
    let centroid = [(heel + toe) / 3.0, 0.0, -2.0 * ah / 3.0];
    let t = w.foot_length * GYRATION.foot;
    let inertia = [mf * (0.3 * t).powi(2), mf * t * t, mf * t * t];
    let _ = writeln!(
        x,
        "            <inertial pos=\"{}\" mass=\"{}\" diaginertia=\"{}\"/>",
        v3(centroid),
        num(mf),
        v3(inertia)
    );
    let thick = SOLE_THICKNESS * ah;
    let centre = [0.5 * (heel + toe), 0.0, -ah + 0.5 * thick];
    let half = [0.5 * w.foot_length, 0.5 * w.foot_breadth, 0.5 * thick];
    let _ = writeln!(
        x,
        "            <geom name=\"{p}_sole\" type=\"box\" pos=\"{}\" size=\"{}\" mass=\"0\" contype=\"1\" conaffinity=\"1\" condim=\"3\"/>",
        v3(centre),
        v3(half)
    );
    let site = 0.01 * w.height;
    let _ =
        writeln!(x, "            <site name=\"{p}_heel\" pos=\"{}\" size=\"{}\"/>", v3([heel, 0.0, -ah]), num(site));
    let _ = writeln!(x, "            <site name=\"{p}_toe\" pos=\"{}\" size=\"{}\"/>", v3([toe, 0.0, -ah]), num(site));
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_mass_is_in_the_model_once() {
        let cfg = crate::config::parse("[walker]\nheight_m = 1.75\nmass_kg = 70\n", "t").unwrap();
        let x = mjcf(&cfg.walker, &MjcfOptions::for_walker(&cfg.walker, cfg.stability.gravity_m_s2));
        let total: f64 = x
            .match_indices("<inertial ")
            .map(|(i, _)| {
                let rest = &x[i..];
                let a = rest.find("mass=\"").unwrap() + 6;
                rest[a..a + rest[a..].find('"').unwrap()].parse::<f64>().unwrap()
            })
            .sum();
        assert!((total - cfg.walker.segment_mass.total()).abs() < 1e-9, "{total}");
        for j in JOINTS {
            assert_eq!(x.matches(&format!("<joint name=\"{j}\"")).count(), 1, "{j}");
            assert_eq!(x.matches(&format!("joint=\"{j}\"")).count(), 1, "{j} has one servo");
        }
    }
}
