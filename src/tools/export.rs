//! `iziman export`'s files that need more than the pure exporters: the MCAP container around
//! the ROS 2 messages of [`crate::export::ros2`], built from a run directory.

use std::collections::BTreeMap;
use std::io::Cursor;
use std::path::Path;

use crate::export::joints::JointTrajectory;
use crate::export::ros2::{FrameMarkers, TOPICS, messages, schemas};
use crate::model::walker::Walker;
use crate::rundir::{HEEL, L, R, ReadError, TOE, read_trajectory, support_of};

/// Why the MCAP could not be made.
#[derive(Debug, thiserror::Error)]
pub enum McapExportError {
    /// The run directory could not be read.
    #[error(transparent)]
    Read(#[from] ReadError),
    /// The walk cannot be exported.
    #[error(transparent)]
    Export(#[from] crate::export::joints::ExportError),
    /// The container could not be written.
    #[error("cannot write the MCAP: {0}")]
    Mcap(#[from] mcap::McapError),
}

/// The MCAP of the run in `dir`: the URDF, joint states, pelvis transforms and markers per frame.
pub fn mcap_of(dir: &Path, walker: &Walker, urdf: &str) -> Result<Vec<u8>, McapExportError> {
    let rows = read_trajectory(dir)?;
    let traj = JointTrajectory::from_rows(&rows)?;
    let breadth = walker.foot_breadth;
    let markers: Vec<FrameMarkers> = rows
        .iter()
        .map(|r| FrameMarkers {
            com: [r.com.x, r.com.y, r.com.z],
            zmp: r.zmp.map(|z| [z[0], z[1]]),
            polygon: support_of(r, breadth).map(|p| p.vertices().to_vec()).unwrap_or_default(),
        })
        .collect();
    // Every distinct planted sole, once.
    let mut steps: Vec<[[f64; 2]; 4]> = Vec::new();
    for r in &rows {
        for (leg, side) in [(L, "left"), (R, "right")] {
            if r.support == "both" || r.support == side {
                let s = crate::model::polygon::sole_corners(&r.p[leg + HEEL], &r.p[leg + TOE], breadth);
                let same = |o: &[[f64; 2]; 4]| {
                    (0..4).all(|i| (o[i][0] - s[i][0]).abs() < 1e-9 && (o[i][1] - s[i][1]).abs() < 1e-9)
                };
                if !steps.iter().any(same) {
                    steps.push(s);
                }
            }
        }
    }
    let mut out = Cursor::new(Vec::new());
    {
        let mut w = mcap::Writer::new(&mut out)?;
        let none = BTreeMap::new();
        let mut channels = Vec::new();
        for ((name, text), topic) in schemas().iter().zip(TOPICS) {
            let schema = w.add_schema(name, "ros2msg", text.as_bytes())?;
            channels.push(w.add_channel(schema, topic, "cdr", &none)?);
        }
        let mut seq = [0u32; 4];
        for m in messages(urdf, &traj, &markers, &steps) {
            let ns = (m.t * 1e9).round() as u64;
            let header = mcap::records::MessageHeader {
                channel_id: channels[m.topic],
                sequence: seq[m.topic],
                log_time: ns,
                publish_time: ns,
            };
            seq[m.topic] += 1;
            w.write_to_known_channel(&header, &m.data)?;
        }
        w.finish()?;
    }
    Ok(out.into_inner())
}
