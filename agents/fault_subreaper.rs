//! Fault injection: a child subreaper (as systemd user sessions, tini and CI runners are) that
//! starts a command, SIGKILLs it after a delay, and reports whether any process the command
//! started outlived it: the command's orphans are re-parented here, not to pid 1, so an agent
//! that only watched for `getppid() == 1` would never notice. Prints one JSON line. Used by
//! `tests/it/runtime.rs::agents_die_with_their_launcher_under_a_subreaper`.

use std::process::{Command, ExitCode};
use std::time::{Duration, Instant};

use clap::Parser;

#[derive(Parser)]
struct Args {
    /// Milliseconds between the start of the command and its SIGKILL.
    #[arg(long)]
    kill_after_ms: u64,
    /// How long the orphans get to go, ms.
    #[arg(long, default_value_t = 3000)]
    grace_ms: u64,
    /// The command and its arguments.
    #[arg(last = true, required = true)]
    command: Vec<String>,
}

/// Live (not zombie) children of this process; zombies are reaped on the way and added to `seen`.
fn live_children(seen: &mut std::collections::BTreeSet<i32>) -> Vec<i32> {
    let me = std::process::id();
    let mut out = Vec::new();
    for e in std::fs::read_dir("/proc").into_iter().flatten().flatten() {
        let Ok(pid) = e.file_name().to_string_lossy().parse::<i32>() else { continue };
        let Ok(stat) = std::fs::read_to_string(format!("/proc/{pid}/stat")) else { continue };
        let Some(after) = stat.rfind(')').map(|i| &stat[i + 2..]) else { continue };
        let f: Vec<&str> = after.split(' ').collect();
        if f.get(1).and_then(|p| p.parse::<u32>().ok()) != Some(me) {
            continue;
        }
        seen.insert(pid);
        if f[0] == "Z" {
            // SAFETY: waitpid on our own child that has exited.
            unsafe { libc::waitpid(pid, std::ptr::null_mut(), libc::WNOHANG) };
        } else {
            out.push(pid);
        }
    }
    out
}

fn main() -> ExitCode {
    let args = Args::parse();
    // SAFETY: prctl(PR_SET_CHILD_SUBREAPER) takes a plain integer.
    unsafe { libc::prctl(libc::PR_SET_CHILD_SUBREAPER, 1 as libc::c_ulong) };
    let Ok(mut child) = Command::new(&args.command[0]).args(&args.command[1..]).spawn() else {
        eprintln!("cannot start {:?}", args.command[0]);
        return ExitCode::from(2);
    };
    std::thread::sleep(Duration::from_millis(args.kill_after_ms));
    let _ = child.kill();
    let _ = child.wait();
    let until = Instant::now() + Duration::from_millis(args.grace_ms);
    let mut seen = std::collections::BTreeSet::new();
    let left = loop {
        let live = live_children(&mut seen);
        if live.is_empty() || Instant::now() >= until {
            break live;
        }
        std::thread::sleep(Duration::from_millis(20));
    };
    for &pid in &left {
        // SAFETY: kill and reap our own children, so that nothing outlives this test either.
        unsafe {
            libc::kill(pid, libc::SIGKILL);
            libc::waitpid(pid, std::ptr::null_mut(), 0);
        }
    }
    println!("{{\"orphans_seen\": {}, \"left_alive\": {}}}", seen.len(), left.len());
    ExitCode::SUCCESS
}
