//! Which core each agent process runs on: the core it starts the walk on ([`core_of`], set by the
//! launcher) and, under the legs placement, the core it moves to as the support changes
//! ([`follow`], applied by the agent itself on each frame task: [`Follower`]).
//!
//! Under the legs placement the coordinator stays on the launcher's core (`here`) and the two
//! legs' swarms are on different cores. Which leg is on which follows the support: the support
//! (root) leg's swarms run on the `other` core, the swinging leg's beside the coordinator. In
//! double support only the root leg's swarms search, one after the other, so the coordinator's
//! core runs no search and each hand-over is seen across cores by polling; the stability agent
//! then judges beside the coordinator, while the next frame's first stage (asked ahead) searches
//! on the other core. In single support it judges beside the support leg, whose first stage is
//! the only search the other core has while the coordinator's also runs the swinging leg's.
//! BENCHMARKS.md, "The swarms and the stability agent following the support".

use tracing::debug;

use crate::config::Placement;
use crate::model::gait::Phase;
use crate::model::joint::{JointId, Side};
use crate::protocol::{FrameTask, decode_phase, decode_side};
use crate::runtime::transport::STABILITY;

/// The environment variable that tells a swarm or the stability agent the two cores of the legs
/// placement, `HERE,OTHER` (the coordinator's core first); set by the launcher only under that
/// placement with two cores.
pub const CORES_ENV: &str = "IZIMAN_LEG_CORES";

/// The two cores of the legs placement.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct LegCores {
    /// The launcher's and the coordinator's.
    pub here: usize,
    /// The second core.
    pub other: usize,
}

impl LegCores {
    /// As [`CORES_ENV`] writes them.
    pub fn to_env(self) -> String {
        format!("{},{}", self.here, self.other)
    }

    /// The cores the launcher named in [`CORES_ENV`] (set only under the legs placement with two
    /// cores).
    pub fn from_env() -> Option<Self> {
        Self::parse(&std::env::var(CORES_ENV).ok()?)
    }

    /// From [`CORES_ENV`]'s value; `None` unless it is two different core numbers.
    pub fn parse(s: &str) -> Option<Self> {
        let (a, b) = s.split_once(',')?;
        let (here, other) = (a.trim().parse().ok()?, b.trim().parse().ok()?);
        (here != other && other < libc::CPU_SETSIZE as usize && here < libc::CPU_SETSIZE as usize)
            .then_some(Self { here, other })
    }
}

/// The core the agent in `slot` starts the walk on (`None`: wherever the kernel puts it), with
/// the launcher on `here` and `other` a second core. Under the legs placement the right leg's
/// swarms and the stability agent start on `other`, the coordinator, the left leg's swarms and
/// the controllers on `here`; from the first frame task on, the swarms and the stability agent
/// move as [`follow`] says.
pub fn core_of(placement: Placement, slot: usize, here: Option<usize>, other: Option<usize>) -> Option<usize> {
    let beside_right = (slot < 6 && JointId::ALL[slot].side == Side::Right) || slot == STABILITY;
    match placement {
        Placement::OneCore => here,
        Placement::Kernel => None,
        Placement::Legs if beside_right => other.or(here),
        Placement::Legs => here,
    }
}

/// Whether the agent in `slot` moves with the support under the legs placement: the swarms and
/// the stability agent.
pub fn follows(slot: usize) -> bool {
    slot < 6 || slot == STABILITY
}

/// Under the legs placement, the core of the agent in `slot` during a frame of `phase` rooted on
/// `root`: a swarm of the root leg on `other`, of the swinging leg on `here`; the stability
/// agent on `here` in double support, on `other` in single support. `None` for the other slots
/// (they stay where they started).
pub fn follow(cores: LegCores, slot: usize, phase: Phase, root: Side) -> Option<usize> {
    match slot {
        s if s < 6 => Some(if JointId::ALL[s].side == root { cores.other } else { cores.here }),
        STABILITY => Some(match phase {
            Phase::Double => cores.here,
            Phase::Single => cores.other,
        }),
        _ => None,
    }
}

/// Under the legs placement, the core the agent in `slot` starts the walk on.
pub fn start_core(cores: LegCores, slot: usize) -> usize {
    core_of(Placement::Legs, slot, Some(cores.here), Some(cores.other)).unwrap_or(cores.here)
}

/// Pins thread or process `pid` (0: the calling thread) to `cpu`; whether it took.
/// Async-signal-safe (the launcher calls it between fork and exec).
pub fn pin(pid: i32, cpu: usize) -> bool {
    // SAFETY: a zeroed cpu_set_t is the empty set; sched_setaffinity reads it.
    unsafe {
        let mut set: libc::cpu_set_t = std::mem::zeroed();
        libc::CPU_SET(cpu, &mut set);
        libc::sched_setaffinity(pid, std::mem::size_of::<libc::cpu_set_t>(), &set) == 0
    }
}

/// A core of this process's affinity other than `cpu`, the lowest.
pub fn other_core(cpu: usize) -> Option<usize> {
    // SAFETY: sched_getaffinity fills the set it is given.
    unsafe {
        let mut set: libc::cpu_set_t = std::mem::zeroed();
        if libc::sched_getaffinity(0, std::mem::size_of::<libc::cpu_set_t>(), &mut set) != 0 {
            return None;
        }
        (0..libc::CPU_SETSIZE as usize).find(|&c| c != cpu && libc::CPU_ISSET(c, &set))
    }
}

/// The core the calling thread runs on, if the kernel says.
pub fn current_core() -> Option<usize> {
    // SAFETY: sched_getcpu has no preconditions; it returns -1 on failure.
    usize::try_from(unsafe { libc::sched_getcpu() }).ok()
}

/// An agent's side of [`follow`]: moves the agent's thread to the core of each frame task it
/// receives while the agent polls its inbox; while it sleeps at once (`launch.spin_us = 0`, or
/// backing off on a contended core: `runtime::host::Poller`) back to its start core
/// ([`start_core`]), where more of the hand-overs are wake-ups on one core. A swarm's helper
/// thread (`runtime::team::resting_helper`, big searches only) goes to the other core. Where they
/// run changes only when messages are seen, never what they compute.
#[derive(Debug)]
pub struct Follower {
    cores: LegCores,
    slot: usize,
    /// The core last asked for, and whether the kernel refused it (then it is not asked again).
    asked: Option<(usize, bool)>,
    /// The core the helper thread was last pinned to.
    helper: Option<usize>,
}

impl Follower {
    /// For the agent in `slot`, when the launcher named the legs placement's cores
    /// ([`CORES_ENV`]) and the slot follows the support.
    pub fn from_env(slot: usize) -> Option<Self> {
        let cores = LegCores::from_env()?;
        follows(slot).then_some(Self { cores, slot, asked: None, helper: None })
    }

    /// Moves to the core of task `t` (`polling`: whether the agent polls its inbox) unless
    /// already there (also after anything else pinned the thread elsewhere). A malformed task is
    /// left to the agent to refuse.
    pub fn task(&mut self, t: &FrameTask, polling: bool) {
        let (Ok(phase), Ok(root)) = (decode_phase(t.phase), decode_side(t.root)) else { return };
        let want = match follow(self.cores, self.slot, phase, root) {
            Some(c) if polling => c,
            Some(_) => start_core(self.cores, self.slot),
            None => return,
        };
        // The swarm's helper thread, if it has one, on the core the swarm is not on.
        if let Some(tid) = crate::runtime::team::resting_helper() {
            let away = if want == self.cores.here { self.cores.other } else { self.cores.here };
            if self.helper != Some(away) {
                let took = pin(tid, away);
                debug!(target: "iziman::placement", core = away, took, frame = t.frame, "moved its helper thread");
                self.helper = Some(away);
            }
        }
        if current_core() == Some(want) || self.asked == Some((want, true)) {
            return;
        }
        let took = pin(0, want);
        debug!(
            target: "iziman::placement",
            core = want,
            took,
            follows_support = polling,
            frame = t.frame,
            phase = phase.name(),
            root = root.name(),
            "moved to its core"
        );
        self.asked = Some((want, !took));
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::runtime::transport::{CONTROLLERS, COORDINATOR};

    /// Under the legs placement the right leg's swarms and the stability agent start on the
    /// second core; the coordinator, the left leg's swarms and the controllers on the launcher's.
    /// One core puts everything on the launcher's; without a second core the legs share one.
    #[test]
    fn each_agent_starts_on_the_core_its_placement_names() {
        let (here, other) = (Some(1), Some(0));
        for slot in 0..CONTROLLERS + 3 {
            let right = slot < 6 && JointId::ALL[slot].side == Side::Right;
            let want = if right || slot == STABILITY { other } else { here };
            assert_eq!(core_of(Placement::Legs, slot, here, other), want, "slot {slot}");
            assert_eq!(core_of(Placement::Legs, slot, here, None), here, "slot {slot}, one core only");
            assert_eq!(core_of(Placement::OneCore, slot, here, other), here, "slot {slot}");
            assert_eq!(core_of(Placement::Kernel, slot, here, other), None, "slot {slot}");
        }
        assert_eq!(core_of(Placement::Legs, COORDINATOR, here, other), here);
    }

    /// The root leg's swarms search away from the coordinator; the swinging leg's beside it; the
    /// stability agent beside the coordinator in double support, beside the root leg in single.
    /// Nothing else moves.
    #[test]
    fn the_swarms_and_the_stability_agent_follow_the_support() {
        let c = LegCores { here: 3, other: 1 };
        for phase in [Phase::Double, Phase::Single] {
            for root in [Side::Left, Side::Right] {
                for (slot, id) in JointId::ALL.iter().enumerate() {
                    let want = if id.side == root { 1 } else { 3 };
                    assert_eq!(follow(c, slot, phase, root), Some(want), "{} {phase:?} {root:?}", id.name());
                }
                let judge = if phase == Phase::Double { 3 } else { 1 };
                assert_eq!(follow(c, STABILITY, phase, root), Some(judge));
                for slot in [COORDINATOR, CONTROLLERS, CONTROLLERS + 2] {
                    assert_eq!(follow(c, slot, phase, root), None);
                    assert!(!follows(slot));
                }
            }
        }
    }

    fn task(phase: Phase, root: Side) -> FrameTask {
        let mut t = <FrameTask as zerocopy::FromZeros>::new_zeroed();
        t.phase = phase as u8;
        t.root = root as u8;
        t
    }

    /// The follower puts its thread where [`follow`] says while polling, on the start core
    /// while sleeping, and asks no more for a core the kernel refused. On a machine with one
    /// core the second core does not exist, so only the refusal is seen.
    #[test]
    fn the_follower_moves_its_thread_and_stops_asking_for_a_refused_core() {
        let first = current_core().expect("the kernel names the core");
        let second = other_core(first);
        let cores = LegCores { here: first, other: second.unwrap_or(first + 1) };
        let mut f = Follower { cores, slot: STABILITY, asked: None, helper: None };
        f.task(&task(Phase::Double, Side::Left), true);
        assert_eq!(current_core(), Some(first));
        f.task(&task(Phase::Single, Side::Left), true);
        match second {
            Some(second) => {
                assert_eq!(current_core(), Some(second), "single support: beside the support leg");
                assert_eq!(f.asked, Some((second, false)));
                f.task(&task(Phase::Double, Side::Right), true);
                assert_eq!(current_core(), Some(first), "double support: beside the coordinator");
                f.task(&task(Phase::Double, Side::Right), false);
                assert_eq!(current_core(), Some(second), "sleeping: the start core");
                // Moved by someone else: back where the task says.
                assert!(pin(0, first));
                f.task(&task(Phase::Double, Side::Right), false);
                assert_eq!(current_core(), Some(second));
            }
            None => {
                assert_eq!(current_core(), Some(first));
                assert_eq!(f.asked, Some((first + 1, true)), "the refusal is remembered");
                f.task(&task(Phase::Single, Side::Right), true);
                assert_eq!(f.asked, Some((first + 1, true)), "and not asked again");
            }
        }
    }

    #[test]
    fn the_cores_are_read_back_as_written_and_nothing_else_is_taken() {
        let c = LegCores { here: 0, other: 1 };
        assert_eq!(LegCores::parse(&c.to_env()), Some(c));
        assert_eq!(LegCores::parse(" 2 , 5 "), Some(LegCores { here: 2, other: 5 }));
        for bad in ["", "1", "1,1", "a,b", "1,2,3", "-1,2", "1,99999"] {
            assert_eq!(LegCores::parse(bad), None, "{bad:?}");
        }
    }
}
