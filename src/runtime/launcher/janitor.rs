//! The run's janitor: a small process the launcher starts first, which cleans up after a launcher
//! that could not (SIGKILL, a crash, the OOM killer).
//!
//! It is `iziman janitor --prefix P`, in a process group of its own (a Ctrl-C at the terminal does
//! not reach it), reading its standard input: a pipe whose only writer is the launcher (the write
//! end is close-on-exec, so no agent holds it). The launcher writes the pid of every process it
//! starts there (4 bytes, little-endian). The pipe's end of file means the launcher is gone. At a
//! clean end the launcher has removed the run's files and kills and reaps the janitor before
//! it exits, so nothing happens; otherwise the janitor
//! 1. kills what is left of the run: every process whose command line names the prefix (every
//!    agent gets `--prefix P`) and every process in the group of an agent it was told of (what a
//!    controller script started in the background), until none is left or 5 s have passed (the
//!    agents already die of their parent-death signal; this also takes their descendants);
//! 2. removes the run's files from `/dev/shm` and iceoryx2's roots (`transport::cleanup_prefix`),
//!    then exits.
//!
//! The next run's sweep of dead runs (`transport::cleanup_stale_runs`) stays for a janitor that
//! was killed too.

use std::io::{Read, Write};
use std::os::fd::AsFd;
use std::process::{Child, Command, ExitCode, Stdio};
use std::time::{Duration, Instant};

use crate::runtime::transport;

/// How long the janitor waits for the run's processes to be gone before it removes the files.
const WAIT_FOR_PROCESSES: Duration = Duration::from_secs(5);

/// The launcher's handle on its janitor: killed and reaped when dropped, at the very end of a
/// run (its files removed by then).
pub(super) struct Janitor {
    child: Child,
}

impl Janitor {
    /// Starts the janitor of the run of `prefix` (this executable, `iziman janitor`). `None`, with
    /// a warning, when it cannot be started: the run goes on, and the next run's sweep is what
    /// cleans up after a killed launcher.
    pub fn start(prefix: &str) -> Option<Self> {
        let started = std::env::current_exe().and_then(|exe| {
            use std::os::unix::process::CommandExt;
            Command::new(exe)
                .args(["janitor", "--prefix", prefix])
                .stdin(Stdio::piped())
                .stdout(Stdio::null())
                .stderr(Stdio::null())
                .process_group(0)
                .spawn()
        });
        match started {
            Ok(child) => {
                // Its start-up must not take a core from the agents': it has nothing to do until
                // the launcher dies, and a nice of 19 still gets its share then.
                // SAFETY: setpriority on our own child's pid, which it holds until reaped.
                unsafe { libc::setpriority(libc::PRIO_PROCESS, child.id(), 19) };
                Some(Self { child })
            }
            Err(e) => {
                tracing::warn!(error = %e, "no janitor: if this launcher is killed, the next run removes its files");
                None
            }
        }
    }

    /// The janitor's pid (the launcher's sweep of leftover children spares it).
    pub fn pid(&self) -> u32 {
        self.child.id()
    }

    /// A writer of the janitor's pipe (close-on-exec), for [`announce`].
    pub fn announcer(&self) -> Option<std::fs::File> {
        let fd = self.child.stdin.as_ref()?.as_fd().try_clone_to_owned().ok()?;
        Some(std::fs::File::from(fd))
    }
}

impl Drop for Janitor {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

/// Tells the janitor of a process the launcher started. A janitor that is gone is not an error
/// (the write fails with `EPIPE`; Rust programs ignore `SIGPIPE`).
pub(super) fn announce(to: &mut Option<std::fs::File>, pid: u32) {
    if let Some(f) = to
        && f.write_all(&pid.to_le_bytes()).is_err()
    {
        *to = None;
    }
}

/// The janitor's own body (`iziman janitor --prefix P`): exit code 2 for a prefix that is not a
/// run's (it would name other files and processes).
pub fn serve(prefix: &str) -> ExitCode {
    if !transport::is_run_prefix(prefix) {
        eprintln!("error: invalid --prefix {prefix:?}: expected a run's prefix, iziman_<hex>_<hex>_");
        return ExitCode::from(2);
    }
    let stdin = std::io::stdin();
    if !std::io::IsTerminal::is_terminal(&stdin) {
        // Started by a launcher: what stops the run must not stop its janitor before it is done.
        for sig in [libc::SIGINT, libc::SIGTERM, libc::SIGHUP, libc::SIGQUIT] {
            // SAFETY: setting a signal's disposition to ignore.
            unsafe { libc::signal(sig, libc::SIG_IGN) };
        }
    }
    let mut groups = Vec::new();
    let mut input = stdin.lock();
    let mut pid = [0u8; 4];
    while input.read_exact(&mut pid).is_ok() {
        groups.push(u32::from_le_bytes(pid));
    }
    // End of file: the launcher is gone.
    let me = std::process::id();
    let until = Instant::now() + WAIT_FOR_PROCESSES;
    loop {
        let left = run_processes(prefix, &groups, me);
        for &p in &left {
            // SAFETY: kill(2) with a pid just read from /proc.
            unsafe { libc::kill(p as i32, libc::SIGKILL) };
        }
        if left.is_empty() || Instant::now() >= until {
            break;
        }
        std::thread::sleep(Duration::from_millis(5));
    }
    transport::cleanup_prefix(prefix);
    ExitCode::SUCCESS
}

/// The live processes of a run (zombies are gone for this purpose): those whose command line
/// names `prefix`, and those in the process group of a process in `groups`; never `me`.
fn run_processes(prefix: &str, groups: &[u32], me: u32) -> Vec<u32> {
    let mut out = Vec::new();
    for e in std::fs::read_dir("/proc").into_iter().flatten().flatten() {
        let Some(pid) = e.file_name().to_str().and_then(|s| s.parse::<u32>().ok()) else { continue };
        if pid == me {
            continue;
        }
        let Ok(stat) = std::fs::read_to_string(format!("/proc/{pid}/stat")) else { continue };
        let Some(after) = stat.rfind(')').map(|i| &stat[i + 2..]) else { continue };
        let fields: Vec<&str> = after.split(' ').take(3).collect();
        if matches!(fields.first(), Some(&"Z") | Some(&"X")) {
            continue;
        }
        let in_group = fields.get(2).and_then(|g| g.parse::<u32>().ok()).is_some_and(|g| groups.contains(&g));
        let named = || {
            let mut cmdline = Vec::new();
            std::fs::File::open(format!("/proc/{pid}/cmdline")).and_then(|mut f| f.read_to_end(&mut cmdline)).is_ok()
                && cmdline.split(|&b| b == 0).any(|arg| arg == prefix.as_bytes())
        };
        if in_group || named() {
            out.push(pid);
        }
    }
    out
}
