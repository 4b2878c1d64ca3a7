//! The names of a run directory's files, the trajectory's columns, and the one way every file is
//! written (atomically).

use std::io::Write as _;
use std::path::Path;

/// The trajectory's file name.
pub const TRAJECTORY: &str = "trajectory.csv";
/// The summary's file name.
pub const SUMMARY: &str = "summary.json";
/// The marker of a run that did not finish.
pub const INCOMPLETE: &str = "incomplete.json";
/// The frames an unfinished run committed.
pub const PARTIAL: &str = "trajectory.partial.csv";
/// The directory of a run's plots.
pub const PLOTS: &str = "plots";

/// The CSV header: the contract's column order (further columns may only follow these).
pub const HEADER: &str = "frame,t,phase,support,\
pelvis_x,pelvis_y,pelvis_z,neck_x,neck_y,neck_z,\
l_hip_x,l_hip_y,l_hip_z,l_knee_x,l_knee_y,l_knee_z,l_ankle_x,l_ankle_y,l_ankle_z,\
l_heel_x,l_heel_y,l_heel_z,l_toe_x,l_toe_y,l_toe_z,\
r_hip_x,r_hip_y,r_hip_z,r_knee_x,r_knee_y,r_knee_z,r_ankle_x,r_ankle_y,r_ankle_z,\
r_heel_x,r_heel_y,r_heel_z,r_toe_x,r_toe_y,r_toe_z,\
l_hip_pitch,l_hip_roll,l_knee_pitch,l_ankle_pitch,l_ankle_roll,\
r_hip_pitch,r_hip_roll,r_knee_pitch,r_ankle_pitch,r_ankle_roll,\
com_x,com_y,com_z,margin,fitness";

/// The columns that follow [`HEADER`]: the cart-table ZMP of the written COM path (`zmp_x`,
/// `zmp_y`, m) and its signed distance to the frame's support polygon (`zmp_margin`, m, positive
/// inside).
pub const ZMP_COLUMNS: &str = "zmp_x,zmp_y,zmp_margin";

/// The column after [`ZMP_COLUMNS`]: the trunk's yaw about the vertical through the pelvis,
/// degrees, positive toward the walker's left (0 in every frame unless
/// `gait.trunk_counter_rotation`; [`crate::model::trunk`]).
pub const TRUNK_COLUMN: &str = "trunk_yaw";

/// Index of the left hip in [`Row::p`](crate::rundir::Row::p); the right leg starts at [`R`].
pub const L: usize = 2;
/// Index of the right hip in [`Row::p`](crate::rundir::Row::p).
pub const R: usize = 7;
/// Offsets within a leg.
pub const HIP: usize = 0;
/// Knee offset.
pub const KNEE: usize = 1;
/// Ankle offset.
pub const ANKLE: usize = 2;
/// Heel offset.
pub const HEEL: usize = 3;
/// Toe offset.
pub const TOE: usize = 4;

/// The temporary files [`write_atomic`] is writing now: what [`remove_pending`] removes.
static PENDING: std::sync::Mutex<Vec<std::path::PathBuf>> = std::sync::Mutex::new(Vec::new());

fn pending() -> std::sync::MutexGuard<'static, Vec<std::path::PathBuf>> {
    PENDING.lock().unwrap_or_else(std::sync::PoisonError::into_inner)
}

/// Writes `bytes` to `dir/name` through a temporary file (`.NAME.tmp-PID` beside it) and a
/// rename. The temporary file is created and listed under one lock, so that [`remove_pending`]
/// finds every one that exists.
pub fn write_atomic(dir: &Path, name: &str, bytes: &[u8]) -> std::io::Result<()> {
    sweep_dead(dir, name);
    let tmp = dir.join(format!(".{name}.tmp-{}", std::process::id()));
    let result = (|| {
        let mut f = {
            let mut listed = pending();
            let f = std::fs::File::create(&tmp)?;
            listed.push(tmp.clone());
            f
        };
        f.write_all(bytes)?;
        f.sync_all()?;
        std::fs::rename(&tmp, dir.join(name))
    })();
    if result.is_err() {
        let _ = std::fs::remove_file(&tmp);
    }
    pending().retain(|p| *p != tmp);
    result
}

/// Removes the temporary files `dir/.NAME.tmp-PID` of processes that are gone (killed outright
/// while they wrote `NAME`: nothing ran their clean-up). A live process's, whoever it is, stays.
fn sweep_dead(dir: &Path, name: &str) {
    let prefix = format!(".{name}.tmp-");
    let Ok(entries) = std::fs::read_dir(dir) else { return };
    for e in entries.flatten() {
        let file = e.file_name();
        let pid = file.to_str().and_then(|n| n.strip_prefix(&prefix)).and_then(|p| p.parse::<i32>().ok());
        if pid.is_some_and(process_gone) {
            let _ = std::fs::remove_file(e.path());
        }
    }
}

/// True when no process `pid` exists (a pid of 0 or below never names one).
pub fn process_gone(pid: i32) -> bool {
    // SAFETY: kill with signal 0 only asks whether the process exists.
    pid > 0 && unsafe { libc::kill(pid, 0) != 0 && *libc::__errno_location() == libc::ESRCH }
}

/// Removes every temporary file [`write_atomic`] is writing, and keeps any more from being
/// started: the lock stays taken until the process ends. For a process about to end on a signal
/// (`runtime::signals::remove_pending_on_signal`).
pub fn remove_pending() {
    let listed = pending();
    for p in listed.iter() {
        let _ = std::fs::remove_file(p);
    }
    std::mem::forget(listed);
}
