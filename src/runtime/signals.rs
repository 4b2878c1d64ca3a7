//! Ctrl-C, SIGTERM and SIGHUP (a closed terminal; left ignored under `nohup`), counted from the
//! moment `iziman run` has validated its configuration (before, nothing is written and the
//! default action ends it at once): a signal is never lost and never kills the process by its
//! default action, whatever it is doing. The launcher and the in-process bus look at [`count`];
//! a second signal asks the stop ladder to hurry.

use std::sync::Once;
use std::sync::atomic::{AtomicU32, Ordering};

static COUNT: AtomicU32 = AtomicU32::new(0);
static INSTALL: Once = Once::new();

extern "C" fn on_signal(_: libc::c_int) {
    // Async-signal-safe: one atomic add.
    COUNT.fetch_add(1, Ordering::SeqCst);
}

/// Gives SIGINT and SIGTERM their default action, whatever this process inherited: a parent may
/// have left them ignored (a script's background job, for which the shell ignores SIGINT) or
/// blocked, and `iziman` ends on either at any moment: `iziman run` in its validation by the
/// default action and afterwards through [`install`]'s handler (which would override an ignored
/// disposition anyway). Called first thing in `cli::main`, before any thread is started.
pub fn default_actions() {
    // SAFETY: sigaction(2) reads the dispositions and signal(2) restores a default one;
    // pthread_sigmask(3) on a set built by sigemptyset/sigaddset.
    unsafe {
        for sig in [libc::SIGINT, libc::SIGTERM] {
            let mut old: libc::sigaction = std::mem::zeroed();
            if libc::sigaction(sig, std::ptr::null(), &mut old) == 0 && old.sa_sigaction == libc::SIG_IGN {
                libc::signal(sig, libc::SIG_DFL);
            }
        }
        let mut set: libc::sigset_t = std::mem::zeroed();
        libc::sigemptyset(&mut set);
        libc::sigaddset(&mut set, libc::SIGINT);
        libc::sigaddset(&mut set, libc::SIGTERM);
        libc::pthread_sigmask(libc::SIG_UNBLOCK, &set, std::ptr::null_mut());
    }
}

/// In a child between fork and exec: SIGKILL once the parent `parent` dies, however it dies
/// (the parent-death signal), and the end at once if it has died already (then the signal would
/// never come: the parent is someone else). Only async-signal-safe calls.
///
/// # Safety
///
/// Only in a `pre_exec` closure, where the child has one thread and nothing else to run.
pub unsafe fn die_with_parent(parent: u32) {
    // SAFETY: prctl(2) (variadic: the signal travels as an unsigned long), getppid(2), _exit(2).
    unsafe {
        libc::prctl(libc::PR_SET_PDEATHSIG, libc::SIGKILL as libc::c_ulong);
        if libc::getppid() as u32 != parent {
            libc::_exit(1);
        }
    }
}

/// For the commands that write files and have no stop of their own (`plot`, `view`, `export`,
/// `inspect --chrome`): SIGINT and SIGTERM are taken by a thread of their own, which removes the
/// temporary files being written (`rundir::remove_pending`), says so and ends the process with
/// exit code 130. A Ctrl-C at any moment then leaves the files already finished and no
/// half-written or hidden one. Called before any other thread is started (threads inherit the
/// blocked signals; one started before could take a signal by its default action).
pub fn remove_pending_on_signal() {
    // SAFETY: sigset_t built by sigemptyset/sigaddset; pthread_sigmask(3) on this thread (and so
    // on every thread it starts); sigwait(3) on the same set in the watcher, which alone takes
    // them; _exit(2) ends the process without running anything more.
    unsafe {
        let mut set: libc::sigset_t = std::mem::zeroed();
        libc::sigemptyset(&mut set);
        libc::sigaddset(&mut set, libc::SIGINT);
        libc::sigaddset(&mut set, libc::SIGTERM);
        libc::pthread_sigmask(libc::SIG_BLOCK, &set, std::ptr::null_mut());
        let watcher = std::thread::Builder::new().name("signals".into()).spawn(move || {
            let mut sig = 0;
            libc::sigwait(&set, &mut sig);
            crate::rundir::remove_pending();
            // Not `eprintln!`, which panics on a closed pipe: this thread must reach the exit.
            let _ = std::io::Write::write_all(
                &mut std::io::stderr(),
                b"interrupted: the files being written were removed, those finished stay\n",
            );
            libc::_exit(130);
        });
        if watcher.is_err() {
            // No thread to take them: the default action again (nothing is cleaned, as before).
            libc::pthread_sigmask(libc::SIG_UNBLOCK, &set, std::ptr::null_mut());
        }
    }
}

/// Installs the handler for SIGINT and SIGTERM (once per process), and for SIGHUP (a closed
/// terminal: the same stop) unless this process was started with it ignored, as `nohup` starts
/// a command that is to outlive its terminal.
pub fn install() {
    INSTALL.call_once(|| {
        // SAFETY: sigaction(2) with no new action only reads the disposition.
        let hangup_ignored = unsafe {
            let mut old: libc::sigaction = std::mem::zeroed();
            libc::sigaction(libc::SIGHUP, std::ptr::null(), &mut old) == 0 && old.sa_sigaction == libc::SIG_IGN
        };
        let hangup: &[i32] = if hangup_ignored { &[] } else { &[libc::SIGHUP] };
        for &sig in [libc::SIGINT, libc::SIGTERM].iter().chain(hangup) {
            // SAFETY: a zeroed sigaction with a handler that only touches an atomic; SA_RESTART so
            // that interrupted system calls carry on.
            unsafe {
                let mut sa: libc::sigaction = std::mem::zeroed();
                sa.sa_sigaction = on_signal as *const () as libc::sighandler_t;
                sa.sa_flags = libc::SA_RESTART;
                libc::sigemptyset(&mut sa.sa_mask);
                libc::sigaction(sig, &sa, std::ptr::null_mut());
            }
        }
    });
}

/// How many SIGINT, SIGTERM and SIGHUP this process received since [`install`].
pub fn count() -> u32 {
    COUNT.load(Ordering::SeqCst)
}

/// True once a stop was asked.
pub fn interrupted() -> bool {
    count() > 0
}
