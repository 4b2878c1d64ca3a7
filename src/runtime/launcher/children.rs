//! The agent processes: the command line of each slot, spawning (own process group, parent-death
//! signal, pinning), reaping, and the checks made before anything starts.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use tokio::sync::mpsc;
use tracing::info;

use crate::agents::registry::CLASSICAL;
use crate::config::{Placement, RunConfig};
use crate::model::joint::JointId;
use crate::rundir::AgentProcess;
use crate::runtime::cores::{CORES_ENV, LegCores, core_of, current_core, follows, other_core, pin};
use crate::runtime::host::{controller_index, role_name};
use crate::runtime::launcher::options::{LaunchError, LaunchOptions};
use crate::runtime::local::usable_cores;
use crate::runtime::signals;
use crate::runtime::transport::{
    CONTROLLERS, COORDINATOR, KEY_FD, KEY_FD_ENV, LAUNCHER, PLAN_FD, PLAN_FD_ENV, RunKey, STABILITY,
};

/// A child process exited: its slot, which start of that slot it was and how it ended.
pub(super) struct Exit {
    pub slot: usize,
    pub generation: u32,
    pub status: Option<std::process::ExitStatus>,
}

impl Exit {
    /// How the process ended, for the restart's trace and a failed run's error.
    pub fn why(&self) -> String {
        exit_reason(self.status)
    }
}

/// `status` in words: the exit code, or the signal that killed the process and, for the signals
/// that have one here, what it means.
pub(super) fn exit_reason(status: Option<std::process::ExitStatus>) -> String {
    use std::os::unix::process::ExitStatusExt;
    let Some(status) = status else { return "the process exited".into() };
    if let Some(code) = status.code() {
        return format!("the process exited with code {code}");
    }
    let sig = status.signal().unwrap_or(0);
    let meaning = match sig {
        libc::SIGBUS => " (SIGBUS: a page of shared memory could not be had; is /dev/shm full?)",
        libc::SIGSEGV => " (SIGSEGV)",
        libc::SIGABRT => " (SIGABRT: it aborted)",
        libc::SIGKILL => " (SIGKILL)",
        libc::SIGTERM => " (SIGTERM)",
        _ => "",
    };
    format!("the process was killed by signal {sig}{meaning}")
}

/// The agent processes of a run, by slot.
pub(super) struct Children {
    /// By slot: the core its agent is pinned to, if any (`launch.pin` and the machine), at the
    /// start of the walk.
    cpus: Vec<Option<usize>>,
    /// Under the legs placement with two cores, the two: the swarms and the stability agent
    /// move between them with the support ([`crate::runtime::cores::follow`]).
    legs: Option<LegCores>,
    /// Whether a process started now is pinned at once: once the walk runs (a restart). Before
    /// it, agents start wherever the kernel puts them, so their start-ups use every core, and
    /// are pinned together when the last one is ready ([`Children::pin_all`]).
    pin_at_spawn: bool,
    /// By slot (the launcher's own slot stays empty).
    pub pids: Vec<Option<u32>>,
    /// The process descriptor of each slot's current process, if the kernel gives one.
    pidfds: Vec<Option<std::os::fd::OwnedFd>>,
    generation: Vec<u32>,
    /// Controllers stopped for good after too many failures.
    pub disabled: Vec<bool>,
    exits: mpsc::UnboundedSender<Exit>,
    /// Processes started and not yet reaped.
    pub alive: usize,
    /// Every process started, in start order (peak memory read at the end of the run).
    pub started: Vec<AgentProcess>,
    /// The run's key, written into each agent's key pipe.
    key: RunKey,
    /// The write ends of the key pipes of agents started before the run's services existed
    /// ([`Children::release_keys`]); `None` once the keys are released, and from then on every
    /// agent gets its key as it starts.
    withheld: Option<Vec<std::fs::File>>,
    /// The run's planned model, sealed, inherited by every agent ([`PLAN_FD`]).
    plan: Option<std::os::fd::OwnedFd>,
    /// The janitor's pipe: told the pid of every process started ([`super::janitor`]).
    janitor: Option<std::fs::File>,
}

/// A pipe for the run's key: its read end for an agent to inherit, its write end for the key.
fn key_pipe() -> std::io::Result<(std::os::fd::OwnedFd, std::fs::File)> {
    use std::os::fd::FromRawFd;
    let mut fds = [0i32; 2];
    // SAFETY: pipe2 writes two descriptors into the array it is given.
    if unsafe { libc::pipe2(fds.as_mut_ptr(), libc::O_CLOEXEC) } != 0 {
        return Err(std::io::Error::last_os_error());
    }
    // SAFETY: both descriptors were just made and are owned by nothing else.
    Ok(unsafe { (std::os::fd::OwnedFd::from_raw_fd(fds[0]), std::fs::File::from_raw_fd(fds[1])) })
}

/// Writes the run's key into a key pipe and closes it. 16 bytes fit in any pipe's buffer: this
/// never blocks, whether the agent reads yet or not.
fn write_key(key: &RunKey, write: std::fs::File) {
    use std::io::Write;
    // An agent that died before reading its key is seen by the supervisor as an exit.
    let _ = (&write).write_all(&key.bytes());
}

/// A process descriptor of `pid` (`pidfd_open`): it names that process and no other, even once
/// its pid is reused. `None` where the kernel has none (before Linux 5.3).
fn pidfd(pid: u32) -> Option<std::os::fd::OwnedFd> {
    use std::os::fd::FromRawFd;
    // SAFETY: pidfd_open takes a pid and flags and returns a new descriptor or -1.
    let fd = unsafe { libc::syscall(libc::SYS_pidfd_open, pid as libc::c_int, 0) };
    // SAFETY: a descriptor the kernel just made for this process, owned by nothing else.
    (fd >= 0).then(|| unsafe { std::os::fd::OwnedFd::from_raw_fd(fd as i32) })
}

/// Every agent slot of a run: the built-in agents, then the controllers.
pub fn slots(cfg: &RunConfig) -> Vec<usize> {
    (0..LAUNCHER).chain(CONTROLLERS..CONTROLLERS + cfg.controllers.len()).collect()
}

/// The order the agents of a run are started in: the longest start-ups first, since the walk
/// waits for the last hello — the coordinator (a port to and from every agent), the controllers
/// (programs of the user's, of unknown weight), the stability agent, then the swarms.
pub fn start_order(cfg: &RunConfig) -> Vec<usize> {
    let mut order = slots(cfg);
    order.sort_by_key(|&s| match s {
        COORDINATOR => 0,
        s if s >= CONTROLLERS => 1,
        STABILITY => 2,
        _ => 3,
    });
    order
}

fn command(cfg: &RunConfig, opts: &LaunchOptions, prefix: &str, slot: usize) -> (PathBuf, Vec<String>) {
    let spec = match slot {
        s if s < 6 => cfg.launch.joints.get(JointId::ALL[s].name()).unwrap_or(&cfg.launch.swarm).clone(),
        6 => cfg.stability_command(),
        COORDINATOR => cfg.launch.coordinator.clone(),
        s => cfg.controllers[s - CONTROLLERS].command.clone(),
    };
    let mut program = if spec[0].contains('/') { PathBuf::from(&spec[0]) } else { opts.exe_dir.join(&spec[0]) };
    let mut args: Vec<String> = spec[1..].to_vec();
    // `cargo run` builds only the `iziman` binary: when a built-in agent binary is not beside it,
    // the same agent runs as `iziman agent`.
    let builtin =
        ["iziman-swarm", "iziman-stability", "iziman-zmp", "iziman-coordinator", CLASSICAL].contains(&spec[0].as_str());
    if builtin
        && !program.exists()
        && let Ok(me) = std::env::current_exe()
    {
        program = me;
        args.insert(0, "agent".into());
    }
    let config = std::fs::canonicalize(&opts.config_path).unwrap_or_else(|_| opts.config_path.clone());
    args.extend([
        "--prefix".into(),
        prefix.into(),
        "--config".into(),
        config.display().to_string(),
        "--slot".into(),
        slot.to_string(),
    ]);
    if let Some(s) = opts.seed {
        args.extend(["--seed".into(), s.to_string()]);
    }
    for o in &opts.overrides {
        args.extend(["--set".into(), o.clone()]);
    }
    if let Some(l) = &opts.log {
        args.extend(["--agent-log".into(), l.clone()]);
    }
    if let Some(d) = &opts.trace_dir {
        args.extend(["--trace-dir".into(), d.display().to_string(), "--trace-log".into(), opts.trace_filter.clone()]);
    }
    (program, args)
}

impl Children {
    /// No process yet. Under the one-core placement every agent will run on the launcher's core;
    /// under the legs placement as [`core_of`] says. The keys of the agents started are withheld
    /// until [`Children::release_keys`].
    pub fn new(
        cfg: &RunConfig,
        exits: mpsc::UnboundedSender<Exit>,
        key: RunKey,
        janitor: Option<std::fs::File>,
    ) -> Self {
        let n = CONTROLLERS + cfg.controllers.len();
        let placement = cfg.placement(usable_cores(), true);
        let here = current_core();
        let other = here.and_then(other_core);
        let cpus = (0..n).map(|slot| core_of(placement, slot, here, other)).collect();
        let legs = match (placement, here, other) {
            (Placement::Legs, Some(here), Some(other)) => Some(LegCores { here, other }),
            _ => None,
        };
        info!(placement = ?placement, request_size = cfg.request_size(), "agent placement");
        // The planned walk, made once here and handed to every agent on a sealed in-memory file;
        // without it (no plan, or no memfd) each agent plans the walk itself, as it would alone.
        let plan = crate::config::handover(cfg).and_then(|b| match crate::runtime::transport::sealed_memfd(&b) {
            Ok(fd) => Some(fd),
            Err(e) => {
                tracing::warn!(error = %e, "the plan cannot be handed to the agents: each plans the walk itself");
                None
            }
        });
        Self {
            plan,
            cpus,
            legs,
            pin_at_spawn: false,
            pids: vec![None; n],
            pidfds: (0..n).map(|_| None).collect(),
            generation: vec![0; n],
            disabled: vec![false; n],
            exits,
            alive: 0,
            started: Vec::new(),
            key,
            withheld: Some(Vec::new()),
            janitor,
        }
    }

    /// Writes the run's key to every agent started so far (the run's services exist now: each
    /// agent waits for its key before it opens any), and to every agent started from now on as
    /// it starts.
    pub fn release_keys(&mut self) {
        for write in self.withheld.take().into_iter().flatten() {
            write_key(&self.key, write);
        }
    }

    /// Counts an exit; true when it was the slot's current process (not one already replaced).
    pub fn reaped(&mut self, e: &Exit) -> bool {
        self.alive -= 1;
        let current = self.generation[e.slot] == e.generation;
        if current {
            self.pids[e.slot] = None;
            self.pidfds[e.slot] = None;
        }
        current
    }

    /// Sends `sig` to the process group of `slot`'s agent (every agent leads its own, so a
    /// launch program that is a script takes its children along), and forgets the slot's process
    /// when `forget`. Only while the agent is this launcher's unreaped child: its pid (and so its
    /// group's id) cannot have been reused then. Where the kernel gives a process descriptor, that
    /// is checked first; without one, the slot is cleared the moment its exit is seen.
    pub fn signal(&mut self, slot: usize, sig: i32, forget: bool) {
        let Some(pid) = self.pids[slot] else { return };
        let ours = match &self.pidfds[slot] {
            Some(fd) => {
                use std::os::fd::AsRawFd;
                // SAFETY: pidfd_send_signal with signal 0 only checks the process still exists
                // (a zombie does: not yet reaped).
                unsafe {
                    libc::syscall(
                        libc::SYS_pidfd_send_signal,
                        fd.as_raw_fd(),
                        0,
                        std::ptr::null::<libc::siginfo_t>(),
                        0,
                    ) == 0
                }
            }
            None => true,
        };
        if ours {
            // SAFETY: kill(2) on a process group whose leader is our unreaped child.
            unsafe {
                libc::kill(-(pid as i32), sig);
            }
        }
        if forget {
            self.pids[slot] = None;
            self.pidfds[slot] = None;
        }
    }

    /// Pins every agent to its core (when the last hello is in: the start-ups ran on every core);
    /// agents started from now on are pinned as they start.
    pub fn pin_all(&mut self) {
        self.pin_at_spawn = true;
        for (slot, pid) in self.pids.iter().enumerate() {
            if let (Some(pid), Some(cpu)) = (pid, self.cpus[slot]) {
                // Every thread the agent has by now (a trace writer, say), not only its first.
                let tasks = std::fs::read_dir(format!("/proc/{pid}/task")).into_iter().flatten().flatten();
                let tids: Vec<i32> = tasks.filter_map(|t| t.file_name().to_str()?.parse().ok()).collect();
                for tid in if tids.is_empty() { vec![*pid as i32] } else { tids } {
                    pin(tid, cpu);
                }
            }
        }
    }

    /// Peak resident memory (kB) of every agent still alive, read before it goes.
    pub fn peak_rss(&self) -> BTreeMap<u32, u64> {
        self.pids.iter().flatten().filter_map(|&pid| Some((pid, peak_rss(pid)?))).collect()
    }

    /// Starts the agent of `slot`.
    pub fn spawn(
        &mut self,
        cfg: &RunConfig,
        opts: &LaunchOptions,
        prefix: &str,
        slot: usize,
    ) -> Result<(), LaunchError> {
        use std::os::fd::AsRawFd;
        let (program, args) = command(cfg, opts, prefix, slot);
        let spawn_error = |error| LaunchError::Spawn { program: program.display().to_string(), error };
        let (pipe, key_end) = key_pipe().map_err(spawn_error)?;
        let mut cmd = tokio::process::Command::new(&program);
        cmd.args(&args).stdin(std::process::Stdio::null()).env(KEY_FD_ENV, KEY_FD.to_string()).kill_on_drop(true);
        let cpu = if self.pin_at_spawn { self.cpus[slot] } else { None };
        let (launcher, key_fd) = (std::process::id(), pipe.as_raw_fd());
        let plan_fd = self.plan.as_ref().map_or(-1, |f| f.as_raw_fd());
        if plan_fd >= 0 {
            cmd.env(PLAN_FD_ENV, PLAN_FD.to_string());
        }
        if let Some(legs) = self.legs.filter(|_| follows(slot)) {
            cmd.env(CORES_ENV, legs.to_env());
        }
        // SAFETY: only async-signal-safe calls between fork and exec.
        unsafe {
            cmd.pre_exec(move || {
                if let Some(cpu) = cpu {
                    pin(0, cpu);
                }
                // Its own process group: a Ctrl-C at the terminal reaches the launcher only, which
                // then stops the agents in order. The parent-death signal kills the agent if the
                // launcher dies, however it dies.
                libc::setpgid(0, 0);
                signals::die_with_parent(launcher);
                // The key's pipe and the plan's file on their agreed descriptors, kept open across
                // exec. Each goes through a copy above both numbers first, so that placing one
                // never closes the other (dup2 clears close-on-exec, but not when the descriptor
                // already is that number: hence the F_SETFD).
                let high = |fd: i32| if fd < 0 { -1 } else { libc::fcntl(fd, libc::F_DUPFD_CLOEXEC, 10) };
                let (k, p) = (high(key_fd), high(plan_fd));
                let place = |from: i32, to: i32| libc::dup2(from, to) >= 0 && libc::fcntl(to, libc::F_SETFD, 0) >= 0;
                if k < 0 || !place(k, KEY_FD) || (plan_fd >= 0 && (p < 0 || !place(p, PLAN_FD))) {
                    return Err(std::io::Error::last_os_error());
                }
                Ok(())
            });
        }
        let spawned = cmd.spawn();
        drop(pipe);
        let mut child = spawned.map_err(spawn_error)?;
        match &mut self.withheld {
            Some(withheld) => withheld.push(key_end),
            None => write_key(&self.key, key_end),
        }
        let pid = child.id().unwrap_or(0);
        super::janitor::announce(&mut self.janitor, pid);
        self.generation[slot] += 1;
        self.pids[slot] = Some(pid);
        self.pidfds[slot] = pidfd(pid);
        self.alive += 1;
        let command =
            std::iter::once(program.display().to_string()).chain(args.iter().cloned()).collect::<Vec<_>>().join(" ");
        self.started.push(AgentProcess {
            role: role_name(cfg, slot),
            pid,
            peak_rss_kb: None,
            command,
            cpu: self.cpus[slot],
        });
        let (tx, generation) = (self.exits.clone(), self.generation[slot]);
        tokio::spawn(async move {
            let status = child.wait().await.ok();
            let _ = tx.send(Exit { slot, generation, status });
        });
        info!(agent = role_name(cfg, slot), pid, "agent started");
        Ok(())
    }
}

/// Checks, before anything is started or written, that every program of the `[launch]` section
/// can be run; the error names the field and the program.
pub fn check_programs(cfg: &RunConfig, opts: &LaunchOptions) -> Result<(), String> {
    for slot in slots(cfg) {
        let (program, _) = command(cfg, opts, "check", slot);
        let runnable = std::fs::metadata(&program)
            .map(|m| {
                use std::os::unix::fs::PermissionsExt;
                m.is_file() && m.permissions().mode() & 0o111 != 0
            })
            .unwrap_or(false);
        if !runnable {
            let field = match slot {
                s if s < 6 && cfg.launch.joints.contains_key(JointId::ALL[s].name()) => {
                    format!("launch.joints.{}", JointId::ALL[s].name())
                }
                s if s < 6 => "launch.swarm".to_string(),
                6 => "launch.stability".to_string(),
                COORDINATOR => "launch.coordinator".to_string(),
                s => format!("controller[{}].command", s - CONTROLLERS),
            };
            let hint = if controller_index(slot).is_some() {
                " (a controller of your own must be built first, e.g. `cargo build --release --workspace`)"
            } else {
                ""
            };
            return Err(format!(
                "invalid {field} {:?}: no executable program there{hint}",
                program.display().to_string()
            ));
        }
    }
    Ok(())
}

/// Peak resident set size of a live process, kB (`VmHWM`).
fn peak_rss(pid: u32) -> Option<u64> {
    let status = std::fs::read_to_string(format!("/proc/{pid}/status")).ok()?;
    let line = status.lines().find(|l| l.starts_with("VmHWM:"))?;
    line.split_whitespace().nth(1)?.parse().ok()
}

/// The directory of the running executable (where the agent binaries are).
pub fn exe_dir() -> PathBuf {
    std::env::current_exe().ok().and_then(|p| p.parent().map(Path::to_path_buf)).unwrap_or_else(|| PathBuf::from("."))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A restart's reason says how the agent ended: its exit code, or the signal by number and
    /// name, and for SIGBUS what it means here (wait statuses as waitpid(2) gives them).
    #[test]
    fn an_exit_is_told_by_its_code_or_its_signal() {
        use std::os::unix::process::ExitStatusExt;
        let of = |raw| exit_reason(Some(std::process::ExitStatus::from_raw(raw)));
        assert_eq!(of(3 << 8), "the process exited with code 3");
        assert_eq!(of(libc::SIGABRT), "the process was killed by signal 6 (SIGABRT: it aborted)");
        assert!(of(libc::SIGBUS).starts_with("the process was killed by signal 7 (SIGBUS: a page of shared memory"));
        assert_eq!(of(libc::SIGUSR1), "the process was killed by signal 10");
        assert_eq!(exit_reason(None), "the process exited");
    }

    /// Every slot is started once: the coordinator first, the controllers next, the swarms last.
    #[test]
    fn the_longest_start_ups_begin_first() {
        let path = concat!(env!("CARGO_MANIFEST_DIR"), "/config/plugin-demo.toml");
        let cfg = crate::config::load(Path::new(path)).expect("the shipped configuration loads");
        let order = start_order(&cfg);
        let mut sorted = order.clone();
        sorted.sort_unstable();
        assert_eq!(sorted, slots(&cfg), "each slot once");
        let n = cfg.controllers.len();
        assert!(n > 0);
        assert_eq!(order[0], COORDINATOR);
        assert!(order[1..=n].iter().all(|&s| s >= CONTROLLERS));
        assert_eq!(order[n + 1], STABILITY);
        assert_eq!(order[n + 2..], [0, 1, 2, 3, 4, 5]);
    }
}
