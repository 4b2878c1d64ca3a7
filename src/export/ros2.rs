//! The walk as ROS 2 messages in one MCAP file (Foxglove, `ros2 bag`): the robot description
//! (`std_msgs/String` on `/robot_description`, the URDF), per frame the joint states
//! (`sensor_msgs/JointState` on `/joint_states`), the pelvis's transform (`tf2_msgs/TFMessage`
//! on `/tf`, `world` → `pelvis`) and markers for the COM, the ZMP, the support polygon and the
//! footsteps (`visualization_msgs/MarkerArray` on `/markers`). Messages are CDR (little endian),
//! each channel carrying its `ros2msg` schema with its dependencies, as `ros2 bag` writes them.
//! This module builds the messages; `tools::export` puts them into the MCAP container.

use crate::export::joints::JointTrajectory;

/// A CDR (XCDR1, little endian) message under construction: the encapsulation header, then
/// every primitive aligned to its size from the end of the header.
#[derive(Debug, Default)]
pub struct Cdr {
    buf: Vec<u8>,
}

impl Cdr {
    /// A message with its encapsulation header (`CDR_LE`).
    pub fn new() -> Self {
        Self { buf: vec![0x00, 0x01, 0x00, 0x00] }
    }

    fn align(&mut self, n: usize) {
        while !(self.buf.len() - 4).is_multiple_of(n) {
            self.buf.push(0);
        }
    }

    /// `int32`.
    pub fn i32(&mut self, v: i32) -> &mut Self {
        self.align(4);
        self.buf.extend_from_slice(&v.to_le_bytes());
        self
    }

    /// `uint32`.
    pub fn u32(&mut self, v: u32) -> &mut Self {
        self.align(4);
        self.buf.extend_from_slice(&v.to_le_bytes());
        self
    }

    /// `uint8`, `bool`, `int8`.
    pub fn u8(&mut self, v: u8) -> &mut Self {
        self.buf.push(v);
        self
    }

    /// `float32`.
    pub fn f32(&mut self, v: f32) -> &mut Self {
        self.align(4);
        self.buf.extend_from_slice(&v.to_le_bytes());
        self
    }

    /// `float64`.
    pub fn f64(&mut self, v: f64) -> &mut Self {
        self.align(8);
        self.buf.extend_from_slice(&v.to_le_bytes());
        self
    }

    /// `string`: its length with the terminating NUL, the bytes, the NUL.
    pub fn string(&mut self, s: &str) -> &mut Self {
        self.u32(s.len() as u32 + 1);
        self.buf.extend_from_slice(s.as_bytes());
        self.buf.push(0);
        self
    }

    /// A sequence's length.
    pub fn len(&mut self, n: usize) -> &mut Self {
        self.u32(n as u32)
    }

    /// `builtin_interfaces/Time` at `t` seconds.
    pub fn time(&mut self, t: f64) -> &mut Self {
        let ns = (t * 1e9).round() as u64;
        self.i32((ns / 1_000_000_000) as i32).u32((ns % 1_000_000_000) as u32)
    }

    /// `std_msgs/Header`.
    pub fn header(&mut self, t: f64, frame: &str) -> &mut Self {
        self.time(t).string(frame)
    }

    /// The bytes.
    pub fn bytes(&self) -> &[u8] {
        &self.buf
    }
}

const SEPARATOR: &str = "================================================================================\n";

const TIME: &str = "MSG: builtin_interfaces/Time\nint32 sec\nuint32 nanosec\n";
const HEADER: &str = "MSG: std_msgs/Header\nbuiltin_interfaces/Time stamp\nstring frame_id\n";
const VECTOR3: &str = "MSG: geometry_msgs/Vector3\nfloat64 x\nfloat64 y\nfloat64 z\n";
const QUATERNION: &str = "MSG: geometry_msgs/Quaternion\nfloat64 x\nfloat64 y\nfloat64 z\nfloat64 w\n";
const POINT: &str = "MSG: geometry_msgs/Point\nfloat64 x\nfloat64 y\nfloat64 z\n";
const POSE: &str = "MSG: geometry_msgs/Pose\ngeometry_msgs/Point position\ngeometry_msgs/Quaternion orientation\n";
const COLOR: &str = "MSG: std_msgs/ColorRGBA\nfloat32 r\nfloat32 g\nfloat32 b\nfloat32 a\n";
const DURATION: &str = "MSG: builtin_interfaces/Duration\nint32 sec\nuint32 nanosec\n";

/// A `ros2msg` schema: the message's own fields, then each dependency after a separator.
fn schema(main: &str, deps: &[&str]) -> String {
    let mut s = main.to_string();
    for d in deps {
        s.push_str(SEPARATOR);
        s.push_str(d);
    }
    s
}

/// The four message types: (schema name, schema text).
pub fn schemas() -> [(&'static str, String); 4] {
    [
        ("std_msgs/msg/String", "string data\n".to_string()),
        (
            "sensor_msgs/msg/JointState",
            schema(
                "std_msgs/Header header\nstring[] name\nfloat64[] position\nfloat64[] velocity\nfloat64[] effort\n",
                &[HEADER, TIME],
            ),
        ),
        (
            "tf2_msgs/msg/TFMessage",
            schema(
                "geometry_msgs/TransformStamped[] transforms\n",
                &[
                    "MSG: geometry_msgs/TransformStamped\nstd_msgs/Header header\nstring child_frame_id\ngeometry_msgs/Transform transform\n",
                    HEADER,
                    TIME,
                    "MSG: geometry_msgs/Transform\ngeometry_msgs/Vector3 translation\ngeometry_msgs/Quaternion rotation\n",
                    VECTOR3,
                    QUATERNION,
                ],
            ),
        ),
        (
            "visualization_msgs/msg/MarkerArray",
            schema(
                "visualization_msgs/Marker[] markers\n",
                &[
                    "MSG: visualization_msgs/Marker\nint32 ARROW=0\nint32 CUBE=1\nint32 SPHERE=2\nint32 CYLINDER=3\nint32 LINE_STRIP=4\nint32 LINE_LIST=5\nint32 CUBE_LIST=6\nint32 SPHERE_LIST=7\nint32 POINTS=8\nint32 TEXT_VIEW_FACING=9\nint32 MESH_RESOURCE=10\nint32 TRIANGLE_LIST=11\nint32 ADD=0\nint32 MODIFY=0\nint32 DELETE=2\nint32 DELETEALL=3\nstd_msgs/Header header\nstring ns\nint32 id\nint32 type\nint32 action\ngeometry_msgs/Pose pose\ngeometry_msgs/Vector3 scale\nstd_msgs/ColorRGBA color\nbuiltin_interfaces/Duration lifetime\nbool frame_locked\ngeometry_msgs/Point[] points\nstd_msgs/ColorRGBA[] colors\nstring text\nstring mesh_resource\nbool mesh_use_embedded_materials\n",
                    HEADER,
                    TIME,
                    POSE,
                    POINT,
                    QUATERNION,
                    VECTOR3,
                    COLOR,
                    DURATION,
                ],
            ),
        ),
    ]
}

/// What one frame's markers show.
#[derive(Debug, Clone, PartialEq)]
pub struct FrameMarkers {
    /// Whole-body COM, m.
    pub com: [f64; 3],
    /// The cart-table ZMP on the ground, when the run has it.
    pub zmp: Option<[f64; 2]>,
    /// The support polygon's corners on the ground.
    pub polygon: Vec<[f64; 2]>,
}

/// One `visualization_msgs/Marker` with points (or none) in `world`.
struct Marker<'a> {
    ns: &'a str,
    id: i32,
    kind: i32,
    at: [f64; 3],
    scale: [f64; 3],
    color: [f32; 4],
    points: &'a [[f64; 3]],
}

fn marker(c: &mut Cdr, t: f64, m: &Marker) {
    c.header(t, "world").string(m.ns).i32(m.id).i32(m.kind).i32(0);
    c.f64(m.at[0]).f64(m.at[1]).f64(m.at[2]).f64(0.0).f64(0.0).f64(0.0).f64(1.0);
    c.f64(m.scale[0]).f64(m.scale[1]).f64(m.scale[2]);
    c.f32(m.color[0]).f32(m.color[1]).f32(m.color[2]).f32(m.color[3]);
    c.i32(0).u32(0).u8(0);
    c.len(m.points.len());
    for p in m.points {
        c.f64(p[0]).f64(p[1]).f64(p[2]);
    }
    c.len(0).string("").string("").u8(0);
}

/// The topics, in the order of [`schemas`].
pub const TOPICS: [&str; 4] = ["/robot_description", "/joint_states", "/tf", "/markers"];

/// One message: its topic (an index into [`TOPICS`]), its time from the walk's start (s) and
/// its CDR bytes.
#[derive(Debug, Clone, PartialEq)]
pub struct Message {
    /// Index into [`TOPICS`] and [`schemas`].
    pub topic: usize,
    /// Seconds from the first frame.
    pub t: f64,
    /// CDR.
    pub data: Vec<u8>,
}

/// Every message of the walk, in time order: the description once, then per tick its joint
/// states, transform and markers (`markers[k]` for tick `k`; the footsteps are the distinct
/// planted soles, drawn on every tick).
pub fn messages(
    urdf: &str,
    traj: &JointTrajectory,
    markers: &[FrameMarkers],
    footsteps: &[[[f64; 2]; 4]],
) -> Vec<Message> {
    let mut out = Vec::new();
    let t0 = traj.t.first().copied().unwrap_or(0.0);
    let mut c = Cdr::new();
    c.string(urdf);
    out.push(Message { topic: 0, t: 0.0, data: c.buf });
    let none: Vec<[f64; 3]> = Vec::new();
    let soles: Vec<[f64; 3]> = footsteps
        .iter()
        .flat_map(|s| (0..4).flat_map(move |i| [s[i], s[(i + 1) % 4]]))
        .map(|p| [p[0], p[1], 0.0])
        .collect();
    for (k, (t, q)) in traj.t.iter().zip(&traj.q).enumerate() {
        let t = t - t0;
        let mut c = Cdr::new();
        c.header(t, "").len(traj.joints.len());
        for n in &traj.joints {
            c.string(n);
        }
        c.len(traj.joints.len());
        for v in &q[7..] {
            c.f64(*v);
        }
        c.len(0).len(0);
        out.push(Message { topic: 1, t, data: c.buf });
        let mut c = Cdr::new();
        c.len(1).header(t, "world").string("pelvis");
        c.f64(q[0]).f64(q[1]).f64(q[2]);
        // ROS orders a quaternion x, y, z, w; `qpos` w, x, y, z.
        c.f64(q[4]).f64(q[5]).f64(q[6]).f64(q[3]);
        out.push(Message { topic: 2, t, data: c.buf });
        let Some(m) = markers.get(k) else { continue };
        let mut polygon: Vec<[f64; 3]> = m.polygon.iter().map(|p| [p[0], p[1], 0.0]).collect();
        if let Some(first) = polygon.first().copied() {
            polygon.push(first);
        }
        let s = 0.02 * (q[2].abs() + 0.1);
        let list = [
            Marker {
                ns: "com",
                id: 0,
                kind: 2,
                at: m.com,
                scale: [s, s, s],
                color: [0.1, 0.63, 0.24, 1.0],
                points: &none,
            },
            Marker {
                ns: "zmp",
                id: 1,
                kind: 3,
                at: m.zmp.map_or([0.0; 3], |z| [z[0], z[1], 0.0]),
                scale: [s, s, 0.1 * s],
                color: [1.0, 0.55, 0.0, if m.zmp.is_some() { 1.0 } else { 0.0 }],
                points: &none,
            },
            Marker {
                ns: "support",
                id: 2,
                kind: 4,
                at: [0.0; 3],
                scale: [0.2 * s, 0.0, 0.0],
                color: [0.5, 0.5, 0.5, 1.0],
                points: &polygon,
            },
            Marker {
                ns: "footsteps",
                id: 3,
                kind: 5,
                at: [0.0; 3],
                scale: [0.1 * s, 0.0, 0.0],
                color: [0.2, 0.2, 0.8, 0.8],
                points: &soles,
            },
        ];
        let mut c = Cdr::new();
        c.len(list.len());
        for mk in &list {
            marker(&mut c, t, mk);
        }
        out.push(Message { topic: 3, t, data: c.buf });
    }
    out
}
