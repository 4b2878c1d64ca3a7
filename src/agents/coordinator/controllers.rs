//! The controllers' part of a frame: ask each for its command on the swarms' candidate, screen
//! what they answer, and settle every searched joint between the swarm and the controllers by
//! rank (`crate::search::arbitration`).

use tracing::{debug, info, warn};

use crate::agents::Addr;
use crate::agents::coordinator::bus::{Bus, BusError, WalkError};
use crate::agents::coordinator::state::Coordinator;
use crate::model::coords::{Coords, coords};
use crate::model::joint::JointMask;
use crate::model::objective::Task;
use crate::protocol::{Command, CommandRequest, FrameTask, Msg};
use crate::search::arbitration::{Candidate, Choice, Decision, Source, decide};

impl Coordinator {
    /// Asks every controller for its command on this frame, given the swarms' candidate. A
    /// controller that is silent, floods, was restarted or is disabled gives no command; every
    /// entry that is non-finite, out of range or for a joint it does not claim is rejected. Each
    /// case is traced; none stops the walk.
    pub(super) fn gather(
        &mut self,
        bus: &mut dyn Bus,
        task: &Task,
        attempt: u32,
        swarm: &Coords,
    ) -> Result<Vec<Command>, WalkError> {
        let mut out = Vec::with_capacity(self.controllers.len());
        let active = task.active_joints().into_iter().fold(JointMask::NONE, JointMask::with);
        let frame = task.frame;
        for i in 0..self.controllers.len() {
            let addr = Addr::Controller(i as u8);
            let req = CommandRequest {
                task: self.task_message(task, attempt),
                controller: i as u8,
                claims: self.controllers[i].claims.0,
                active: active.0,
                reserved: [0; 5],
                context: *swarm,
            };
            let sent = bus.send(addr, &Msg::Request(req));
            let accept = move |m: &Msg| matches!(m, Msg::Command(c) if c.frame == frame && c.attempt == attempt);
            let got = sent.and_then(|_| bus.recv(addr, &accept));
            let cmd = match got {
                Ok(Msg::Command(c)) => c,
                Ok(other) => {
                    self.reject(i, &req.task, "malformed", format!("answered with {}", other.kind_name()));
                    continue;
                }
                Err(BusError::Silent(_)) => {
                    self.reject(i, &req.task, "timeout", "no command within its deadline; restart asked".into());
                    continue;
                }
                Err(BusError::Flooding(_)) => {
                    let why = "too many messages outside the protocol; restart asked";
                    self.reject(i, &req.task, "flooding", why.into());
                    continue;
                }
                Err(BusError::Restarted(_)) => {
                    let why = "the controller was restarted before it answered";
                    self.reject(i, &req.task, "restarted", why.into());
                    continue;
                }
                Err(BusError::Unavailable(_)) => {
                    let name = self.controllers[i].name.as_str();
                    debug!(controller = name, frame, "controller unavailable (restarting or disabled)");
                    continue;
                }
                Err(BusError::Agent { message, .. }) => {
                    self.reject(i, &req.task, "refused", message);
                    continue;
                }
                Err(e) => return Err(e.into()),
            };
            if let Some(kept) = self.screen(i, &req.task, &cmd, active) {
                out.push(Command { mask: kept.0, ..cmd });
            }
        }
        Ok(out)
    }

    /// The joints of controller `i`'s command that may join the arbitration: claimed, finite,
    /// within ±π and searched in this frame. `None` when the whole command is malformed.
    fn screen(&mut self, i: usize, task: &FrameTask, cmd: &Command, active: JointMask) -> Option<JointMask> {
        if cmd.controller as usize != i {
            self.reject(i, task, "malformed", format!("signed as controller {}", cmd.controller));
            return None;
        }
        let mask = JointMask(cmd.mask);
        if mask.stray_bits() != 0 {
            self.reject(i, task, "malformed", format!("joint mask {:#010b} names no joint", cmd.mask));
            return None;
        }
        let claims = self.controllers[i].claims;
        let mut kept = JointMask::NONE;
        for j in mask.joints() {
            let v = cmd.coords[j.index()];
            if !claims.contains(j) {
                self.reject(i, task, "foreign_joint", format!("commanded {}, which it does not claim", j.name()));
            } else if !v.iter().all(|x| x.is_finite()) {
                self.reject(i, task, "non_finite", format!("{} = {:?}", j.name(), v));
            } else if v.iter().any(|x| x.abs() > std::f64::consts::PI) {
                self.reject(i, task, "out_of_range", format!("{} = {:?}, beyond ±π", j.name(), v));
            } else if active.contains(j) {
                kept = kept.with(j);
            } else {
                self.ignored(i, task, j);
            }
        }
        Some(kept)
    }

    /// A command for a joint not searched in this frame (it follows by closure) is ignored: the
    /// first per controller is a warning, saying so; the rest are traced at `debug`.
    fn ignored(&mut self, i: usize, task: &FrameTask, j: crate::model::joint::JointId) {
        let name = self.controllers[i].name.as_str();
        let (frame, attempt, joint) = (task.frame, task.attempt, j.name());
        let why = "not searched in this frame: its angle follows from the chain's closure (Request::active)";
        if self.warned.insert((i, "not_searched")) {
            warn!(target: "iziman::controller", controller = name, frame, attempt, joint, why, "command ignored (later ones at debug)");
        } else {
            debug!(target: "iziman::controller", controller = name, frame, attempt, joint, why, "command ignored");
        }
    }

    /// Traces a rejected command. Every rejection is traced; only the first of each kind per
    /// controller reaches the terminal as a warning, so a broken controller cannot drown the log.
    fn reject(&mut self, i: usize, task: &FrameTask, reason: &'static str, detail: String) {
        let name = self.controllers[i].name.as_str();
        let (frame, attempt) = (task.frame, task.attempt);
        if self.warned.insert((i, reason)) {
            warn!(target: "iziman::controller", controller = name, frame, attempt, reason, detail, "command rejected");
        } else {
            info!(target: "iziman::controller", controller = name, frame, attempt, reason, detail, "command rejected");
        }
    }

    /// Settles every searched joint between the swarm and the controllers that commanded it.
    pub(super) fn decisions(&self, task: &Task, swarm: &Coords, commands: &[Command]) -> Vec<Decision> {
        if commands.iter().all(|c| c.mask == 0) {
            return Vec::new();
        }
        let memory = coords(&self.model.walker, &self.memory);
        let mut out = Vec::new();
        for j in task.active_joints() {
            let mut cands =
                vec![Candidate { source: Source::Swarm, rank: self.arbitration.swarm_rank, value: swarm[j.index()] }];
            for c in commands {
                if JointMask(c.mask).contains(j) {
                    let rank = self.controllers[c.controller as usize].rank;
                    cands.push(Candidate {
                        source: Source::Controller(c.controller),
                        rank,
                        value: c.coords[j.index()],
                    });
                }
            }
            if cands.len() > 1 {
                out.push(decide(j, memory[j.index()], cands, self.arbitration.tolerance));
            }
        }
        out
    }

    fn source_name(&self, s: Source) -> &str {
        match s {
            Source::Swarm => "swarm",
            Source::Controller(i) => &self.controllers[i as usize].name,
        }
    }

    /// Traces each decision with the choice the committed posture made (`None`: every posture
    /// of the attempt was vetoed).
    pub(super) fn trace_decisions(&self, task: &Task, attempt: u32, decisions: &[Decision], chosen: Option<&[Choice]>) {
        for (n, d) in decisions.iter().enumerate() {
            let list = d
                .candidates
                .iter()
                .map(|c| format!("{}#{}=({:.5},{:.5})", self.source_name(c.source), c.rank, c.value[0], c.value[1]))
                .collect::<Vec<_>>()
                .join(" ");
            let (winner, reason, choice): (Vec<usize>, &str, String) = match chosen {
                None => (Vec::new(), "all_vetoed", "none".into()),
                Some(ch) => match ch[n] {
                    Choice::Memory => (Vec::new(), "memory_stays", "memory".into()),
                    Choice::Group(0) => (d.groups[0].members.clone(), d.settled.name(), "0".into()),
                    Choice::Group(g) => (d.groups[g].members.clone(), "next_after_veto", g.to_string()),
                },
            };
            let names = |idx: &mut dyn Iterator<Item = usize>| {
                idx.map(|i| self.source_name(d.candidates[i].source).to_string()).collect::<Vec<_>>().join("+")
            };
            let winners = names(&mut winner.iter().copied());
            let losers = names(&mut (0..d.candidates.len()).filter(|i| !winner.contains(i)));
            info!(
                target: "iziman::arbitration",
                frame = task.frame,
                attempt,
                joint = d.joint.name(),
                settled = d.settled.name(),
                reason,
                choice,
                winner = if winners.is_empty() { "none" } else { winners.as_str() },
                losers = losers.as_str(),
                candidates = list.as_str(),
                "arbitration"
            );
        }
    }
}
