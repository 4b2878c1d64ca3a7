//! The one module that names iceoryx2: nodes, services, ports, the wire format, the wake-ups.
//!
//! # Topology
//! Every process has a *slot*: 0 to 5 the joint swarms ([`crate::model::joint::JointId::index`]),
//! 6 the stability agent, 7 the coordinator, 8 the launcher, 9 and up the `[[controller]]`s in
//! the configuration's order. Every slot but the launcher's has two publish-subscribe services, `in/s` (to it, written by the coordinator and the launcher) and
//! `out/s` (from it, read by the coordinator and the launcher), and every slot has an event
//! service `ev/s` that wakes it. After publishing, a sender notifies the receiver's `ev`; a
//! receiver blocks on its own `ev` listener (no spinning) and then drains its subscribers.
//!
//! An agent therefore can only write `out/<its slot>` and read `in/<its slot>`: the coordinator
//! is the only process that reads every agent and writes every agent, so it routes every message.
//!
//! # Isolation
//! Every run has its own prefix (`config.global.prefix`): two runs, or two tests, never see each
//! other's services. [`cleanup_prefix`] removes what a run left in `/dev/shm` (iceoryx2's root,
//! [`root`], is there too) once every process of the run is gone, and the root itself when no
//! other run is using it ([`RootLease`]).
//!
//! # The hierarchy is enforced here
//! The prefix is on every agent's command line, so it is no secret. What gates the ports is:
//! - **The launcher creates every service** ([`Transport::create_services`]) before any agent
//!   has the run's key (the agents start meanwhile and wait for it); agents only open them. An
//!   `out` service admits one publisher (its owner), an `in` service two (the coordinator and
//!   the launcher): a process that arrives later cannot publish.
//! - **Every sample is sealed** with the run's key ([`RunKey`], 16 random bytes the launcher
//!   makes per run and hands each agent on an inherited pipe, never on a command line or in the
//!   environment): a SipHash-2-4 MAC over the service, the kind, the sender, the sequence
//!   number and the message's bytes (the part of the body its kind's decoding reads).
//! - **Every inlet admits only its senders**: `out/<s>` only slot `s`, `in/<s>` only the
//!   coordinator and the launcher (the coordinator's own `in` only the launcher), each with a
//!   sequence number above the last it admitted from that sender (sequence numbers start at the
//!   monotonic clock's nanoseconds, so a restarted sender continues above its predecessor). A
//!   sample that fails any of the three is refused, traced (`message refused`, with why) and
//!   counted, and never reaches the agent.
//!
//! # Wire format
//! [`Wire`] is `#[repr(C)]`: a kind, the sender's slot, a sequence number and the bytes of one of
//! the protocol's message structs, copied into the loaned sample as they are (never serialised).
//! Every field of every message is a plain number, so any bytes at all decode to *some* message of
//! the kind's type (`zerocopy` proves it): a garbled sample is caught by [`Wire::decode`] and the
//! receivers' checks, never undefined behaviour. There is no `unsafe` in this format.

use std::time::Duration;

use iceoryx2::port::listener::{Listener, ListenerWaitError};
use iceoryx2::port::notifier::Notifier;
use iceoryx2::port::publisher::{Publisher, PublisherCreateError};
use iceoryx2::port::subscriber::{Subscriber, SubscriberCreateError};
use iceoryx2::prelude::*;
use iceoryx2_bb_system_types::file_name::FileName;

use siphasher::sip128::{Hasher128, SipHasher24};
use tracing::{info, warn};
use zerocopy::{FromBytes, IntoBytes};

use crate::protocol::{
    Command, CommandRequest, Control, ControlKind, FrameTask, Msg, Proposal, Record, SearchReply, SearchRequest,
    Verdict,
};

/// The iceoryx2 service flavour: inter-process, ports stay on the thread that made them.
pub type Ipc = ipc::Service;

/// Slots of the swarms are 0 to 5; then these.
pub const STABILITY: usize = 6;
/// The coordinator's slot.
pub const COORDINATOR: usize = 7;
/// The launcher's slot.
pub const LAUNCHER: usize = 8;
/// The first controller's slot.
pub const CONTROLLERS: usize = 9;

/// Limits, the same in every process (a process that asks for more than the creator allowed
/// cannot open the service). Restarts leave dead ports behind until the next clean-up, hence the
/// headroom.
/// An `out` service's one publisher is its owner; an `in` service's two are the coordinator and
/// the launcher (the coordinator's own `in` has one, the launcher). A dead publisher's port is freed ([`Transport::cleanup_dead`]) before its
/// successor starts.
const OUT_PUBLISHERS: usize = 1;
const IN_PUBLISHERS: usize = 2;
const MAX_SUBSCRIBERS: usize = 4;
const MAX_NODES: usize = 40;
const MAX_NOTIFIERS: usize = 64;
const MAX_LISTENERS: usize = 4;
/// Samples a subscriber's queue holds. Every publisher's data segment is sized for all its
/// subscribers' queues full (iceoryx2 lends from it until the samples come back), so this sets
/// how much shared memory a run creates, maps and unmaps at every start and stop: at 1,024 a
/// publisher's segment was 3.3 MB, and start plus stop took 1.08–1.16 times as long as at 64
/// (BENCHMARKS.md, "Smaller queues"). An agent has at most a few requests unread (the frame's
/// task, its search, the next frame's asked ahead), and the coordinator waits for each reply;
/// the launcher reads the agents' replies only to drop them, so its queues may overflow, which
/// drops the oldest. A flooding controller's excess is lost the same way, which is why
/// `process_bus::FLOOD_LIMIT` is below this.
pub const BUFFER: usize = 64;
/// The journal's queue (the coordinator's `out`, read by the launcher): it never overflows, so a
/// full queue holds the coordinator until the launcher drains it on its 25 ms tick. It holds the
/// frames of ten ticks at 4,000 frames a second.
const JOURNAL_BUFFER: usize = 1024;

/// The queue length of service `iziman/<dir>/<slot>`: the journal's, or every other's.
fn buffer_of(dir: &str, slot: usize) -> usize {
    if is_journal(dir, slot) { JOURNAL_BUFFER } else { BUFFER }
}

/// Whether `iziman/<dir>/<slot>` is the journal: the coordinator's `out`.
fn is_journal(dir: &str, slot: usize) -> bool {
    dir == "out" && slot == COORDINATOR
}

/// Connections to departed publishers a subscriber keeps while they hold samples it has not read
/// (a restarted agent's predecessor, say; no subscriber here has more than two publishers, and
/// receivers copy each sample out at once). iceoryx2's default, 128, makes every subscriber fill
/// a table of 130 connections as it is made: most of the samples under port opening in a profile
/// of a run's start (BENCHMARKS.md, "Start, stop and posts of a multi-process run").
const EXPIRED_CONNECTIONS: usize = 4;

/// A transport failure.
#[derive(Debug, thiserror::Error)]
#[error("iceoryx2 {what}: {detail}")]
pub struct TransportError {
    /// What was being done.
    pub what: String,
    /// iceoryx2's error.
    pub detail: String,
}

fn err(what: impl Into<String>) -> impl FnOnce(&dyn std::fmt::Debug) -> TransportError {
    let what = what.into();
    move |e| TransportError { what, detail: format!("{e:?}{}", open_files_hint().unwrap_or_default()) }
}

/// The highest soft limit of open files [`raise_open_files`] asks for: enough for any run, and
/// low enough for programs that loop over every possible descriptor.
const OPEN_FILES_WANTED: u64 = 65_536;

/// Raises this process's soft limit of open files toward its hard limit (at most
/// [`OPEN_FILES_WANTED`]), once. iceoryx2 holds descriptors for the shared memory and sockets of
/// every service a process opens: a run's launcher about 200, its coordinator about 140, every
/// other agent about 45 (eight agents, no controllers), and a soft limit set low (`ulimit -Sn
/// 128`) would fail a run the hard limit allows. The agents inherit the raised limit.
fn raise_open_files() -> u64 {
    static ONCE: std::sync::Once = std::sync::Once::new();
    ONCE.call_once(|| {
        if let Some(mut r) = open_files_limits()
            && r.rlim_cur < OPEN_FILES_WANTED.min(r.rlim_max)
        {
            r.rlim_cur = OPEN_FILES_WANTED.min(r.rlim_max);
            // SAFETY: setrlimit(2) of this process, from the limits getrlimit gave.
            unsafe { libc::setrlimit(libc::RLIMIT_NOFILE, &r) };
        }
    });
    open_files_limits().map_or(u64::MAX, |r| r.rlim_cur)
}

/// This process's soft and hard limits of open files.
fn open_files_limits() -> Option<libc::rlimit> {
    // SAFETY: getrlimit(2) into a zeroed rlimit.
    unsafe {
        let mut r: libc::rlimit = std::mem::zeroed();
        (libc::getrlimit(libc::RLIMIT_NOFILE, &mut r) == 0).then_some(r)
    }
}

/// How many files a run's launcher needs open at once for a run of `agents` agents, with room
/// to spare: iceoryx2's shared memory and sockets, about 24 for each agent's services (the
/// launcher held 196 with eight agents, 268 with eleven; the coordinator 138 and 185).
pub fn open_files_needed(agents: usize) -> u64 {
    64 + 24 * agents as u64
}

/// Raises the soft limit of open files as far as the hard limit allows (see
/// [`raise_open_files`]) and returns it, or `Err(limit)` when it is below what a run of `agents`
/// agents needs ([`open_files_needed`]): the launcher refuses such a run before it starts
/// anything, where iceoryx2 would fail halfway through the start with an internal failure.
pub fn check_open_files(agents: usize) -> Result<(), u64> {
    let limit = raise_open_files();
    if limit < open_files_needed(agents) { Err(limit) } else { Ok(()) }
}

/// The shared memory a run of `agents` agents maps, with room to spare, bytes: iceoryx2 sizes
/// each publisher's data segment for all its subscribers' queues full, and a full queue (a
/// flooding controller, a launcher that reads late) touches every page of it. Measured with
/// `du --apparent-size /dev/shm` during runs (ed3f255's queues): 6.0 MB with eight agents,
/// 8.1 MB with eleven (`config/plugin-demo.toml`); about 1.2 MB of it is written in a quiet run.
pub fn shared_memory_needed(agents: usize) -> u64 {
    (512 + 768 * agents as u64) * 1024
}

/// Where iceoryx2 keeps a run's shared memory.
pub const SHARED_MEMORY_DIR: &str = "/dev/shm";

/// The bytes free in [`SHARED_MEMORY_DIR`] for this process, or `None` when it cannot be told.
fn shared_memory_free() -> Option<u64> {
    let path = std::ffi::CString::new(SHARED_MEMORY_DIR).ok()?;
    // SAFETY: statvfs(3) of a NUL-terminated path into a zeroed struct.
    unsafe {
        let mut st: libc::statvfs = std::mem::zeroed();
        (libc::statvfs(path.as_ptr(), &mut st) == 0).then(|| st.f_bavail as u64 * st.f_frsize as u64)
    }
}

/// `Err(free)` when [`SHARED_MEMORY_DIR`] has less room than a run of `agents` agents needs
/// ([`shared_memory_needed`]). The launcher refuses such a run before it starts anything: a
/// tmpfs hands out its pages only when they are first written, so a full one does not fail the
/// creation of a segment but kills whichever process first writes past its end (SIGBUS), the
/// launcher or any agent, halfway through the start or the walk.
pub fn check_shared_memory(agents: usize) -> Result<(), u64> {
    match shared_memory_free() {
        Some(free) if free < shared_memory_needed(agents) => Err(free),
        _ => Ok(()),
    }
}

/// Says why on standard error when this process is killed by SIGBUS, which here means a page of
/// shared memory could not be had (a full [`SHARED_MEMORY_DIR`] after the launcher's check).
/// The launcher then exits with code 1 (its janitor ends the agents and removes the run's files);
/// an agent dies of the signal, as it would without the handler, so that the launcher sees which.
fn explain_bus_errors(launcher: bool) {
    static ONCE: std::sync::Once = std::sync::Once::new();
    static LAUNCHER_PROCESS: std::sync::atomic::AtomicBool = std::sync::atomic::AtomicBool::new(false);
    extern "C" fn on_bus_error(sig: libc::c_int) {
        const MSG: &[u8] = b"error: SIGBUS: a page of shared memory could not be had; is /dev/shm full?\n";
        // SAFETY: async-signal-safe calls only: write(2), a lock-free atomic load, _exit(2),
        // signal(2), raise(3).
        unsafe {
            libc::write(2, MSG.as_ptr().cast(), MSG.len());
            if LAUNCHER_PROCESS.load(std::sync::atomic::Ordering::Relaxed) {
                libc::_exit(1);
            }
            libc::signal(sig, libc::SIG_DFL);
            libc::raise(sig);
        }
    }
    ONCE.call_once(|| {
        LAUNCHER_PROCESS.store(launcher, std::sync::atomic::Ordering::Relaxed);
        // SAFETY: signal(2) installs a handler that only makes async-signal-safe calls.
        unsafe {
            libc::signal(libc::SIGBUS, on_bus_error as *const () as libc::sighandler_t);
        }
    });
}

/// When this process has (nearly) all the files open that it may, what an iceoryx2 failure then
/// means: iceoryx2 reports a descriptor refused as an internal failure.
fn open_files_hint() -> Option<String> {
    let limit = open_files_limits()?.rlim_cur;
    // The directory's own descriptor is among those it lists.
    let open = (std::fs::read_dir("/proc/self/fd").ok()?.count() as u64).saturating_sub(1);
    (open + 16 >= limit).then(|| {
        format!(
            " (this process has {open} files open and may open {limit}: raise the limit, `ulimit -n {}` or more)",
            open_files_needed(8)
        )
    })
}

/// `e`, and when the port was refused because the service has no room left (`full`), why that
/// happens: every port of a run's service belongs to one of its agents, so another process took
/// one — a process of the same user that opened the run's services before the agents did. It can
/// keep the run from starting; it cannot change a walk (ARCHITECTURE.md, "Invariants across
/// folders").
fn taken(mut e: TransportError, full: bool) -> TransportError {
    if full {
        e.detail.push_str(
            " (every port this run's service allows is taken: another process of this user opened the \
             run's services before the run's own processes did)",
        );
    }
    e
}

macro_rules! tr {
    ($e:expr, $what:expr) => {
        $e.map_err(|e| err($what)(&e))
    };
}

/// Bytes in a [`Wire`] body: room for the largest message.
const BODY_WORDS: usize = 96;

/// One sample on any service: a kind, the sender's slot, a sequence number and the message's
/// bytes. The body is plain words, so the sample is `ZeroCopySend` by derive; messages go in and
/// out of it through `zerocopy`, which proves at compile time that every message has no padding
/// and that any bytes are a valid value of it.
#[derive(Clone, Copy, ZeroCopySend)]
#[repr(C)]
#[type_name("iziman::Wire")]
pub struct Wire {
    /// Which message type the body holds (the `wire_kinds!` table).
    pub kind: u32,
    /// The sender's slot.
    pub from: u32,
    /// The sender's sequence number.
    pub seq: u64,
    /// The seal: the MAC of the service, kind, sender, sequence number and message under the run's
    /// key ([`RunKey::seal`]); zero until sealed.
    pub mac: [u64; 2],
    /// The message's bytes, zero past its end.
    pub body: [u64; BODY_WORDS],
}

impl std::fmt::Debug for Wire {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "Wire {{ kind: {}, from: {}, seq: {} }}", self.kind, self.from, self.seq)
    }
}

/// The one table of wire kinds: each message variant, its number and its type. It generates
/// [`Wire::new`] and [`Wire::decode`], so the two can never disagree.
macro_rules! wire_kinds {
    ($($kind:literal => $variant:ident($ty:ty)),* $(,)?) => {
        $(const _: () = assert!(std::mem::size_of::<$ty>() <= BODY_WORDS * 8);)*

        impl Wire {
            /// Wraps a message.
            pub fn new(from: usize, seq: u64, msg: &Msg) -> Self {
                let mut w = Self { kind: 0, from: from as u32, seq, mac: [0; 2], body: [0; BODY_WORDS] };
                let bytes = w.body.as_mut_bytes();
                w.kind = match msg {
                    $(Msg::$variant(m) => {
                        bytes[..std::mem::size_of::<$ty>()].copy_from_slice(m.as_bytes());
                        $kind
                    })*
                };
                w
            }

            /// How many bytes of the body its kind's message takes: all of them for an unknown kind.
            pub fn message_len(&self) -> usize {
                match self.kind {
                    $($kind => std::mem::size_of::<$ty>(),)*
                    _ => BODY_WORDS * 8,
                }
            }

            /// The message, or `None` for an unknown kind.
            pub fn decode(&self) -> Option<Msg> {
                let bytes = self.body.as_bytes();
                match self.kind {
                    $($kind => <$ty>::read_from_prefix(bytes).ok().map(|(m, _)| Msg::$variant(m)),)*
                    _ => None,
                }
            }
        }
    };
}

// Kind 6 carried `Commit` until 2026-12-21 (the next task carries the committed pose); it stays
// unused, so a sample of that kind is refused as unknown.
wire_kinds! {
    1 => Task(FrameTask),
    2 => Search(SearchRequest),
    3 => Reply(SearchReply),
    4 => Proposal(Proposal),
    5 => Verdict(Verdict),
    7 => Control(Control),
    8 => Record(Record),
    9 => Request(CommandRequest),
    10 => Command(Command),
}

/// A fresh prefix for one run: process id and time, so concurrent runs never collide.
pub fn new_prefix() -> String {
    let nanos = std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).map(|d| d.as_nanos()).unwrap_or(0);
    format!("iziman_{:x}_{:x}_", std::process::id(), nanos & 0xFFFF_FFFF_FFFF)
}

/// Whether `s` has the form of [`new_prefix`]'s prefixes, `iziman_<hex>_<hex>_`: a name that
/// stands for one run's files and processes and nothing else.
pub fn is_run_prefix(s: &str) -> bool {
    let hex = |p: &str| !p.is_empty() && p.len() <= 16 && p.bytes().all(|b| b.is_ascii_hexdigit());
    let parts: Option<Vec<&str>> =
        s.strip_prefix("iziman_").and_then(|r| r.strip_suffix('_')).map(|r| r.split('_').collect());
    matches!(parts.as_deref(), Some([pid, time]) if hex(pid) && hex(time))
}

/// The environment variable naming the inherited file descriptor the run's key is read from.
pub const KEY_FD_ENV: &str = "IZIMAN_KEY_FD";
/// The descriptor number the launcher puts the key's pipe on in every agent.
pub const KEY_FD: i32 = 3;

/// The environment variable naming the inherited descriptor of the run's planned model.
pub const PLAN_FD_ENV: &str = "IZIMAN_PLAN_FD";
/// The descriptor number the launcher puts the planned model on in every agent.
pub const PLAN_FD: i32 = 4;

/// An in-memory file holding `bytes`, sealed against any change (`memfd_create`, then
/// `F_SEAL_WRITE | F_SEAL_SHRINK | F_SEAL_GROW | F_SEAL_SEAL`): the launcher writes the run's
/// planned model once and every agent inherits it read-only (`config::run::Handover`).
pub fn sealed_memfd(bytes: &[u8]) -> std::io::Result<std::os::fd::OwnedFd> {
    use std::io::Write;
    use std::os::fd::{AsRawFd, FromRawFd};
    // SAFETY: memfd_create takes a NUL-terminated name and flags; it returns a new descriptor.
    let fd = unsafe { libc::memfd_create(c"iziman-plan".as_ptr(), libc::MFD_CLOEXEC | libc::MFD_ALLOW_SEALING) };
    if fd < 0 {
        return Err(std::io::Error::last_os_error());
    }
    // SAFETY: a descriptor the kernel just made, owned by nothing else.
    let file = unsafe { std::fs::File::from_raw_fd(fd) };
    (&file).write_all(bytes)?;
    let seals = libc::F_SEAL_WRITE | libc::F_SEAL_SHRINK | libc::F_SEAL_GROW | libc::F_SEAL_SEAL;
    // SAFETY: fcntl on a descriptor this function owns.
    if unsafe { libc::fcntl(file.as_raw_fd(), libc::F_ADD_SEALS, seals) } != 0 {
        return Err(std::io::Error::last_os_error());
    }
    Ok(file.into())
}

/// The planned model the launcher handed this agent (the descriptor [`PLAN_FD_ENV`] names, then
/// closed), or `None` when it handed none. Read by offset: every agent shares the file.
pub fn inherited_plan() -> Option<std::io::Result<Vec<u8>>> {
    use std::os::unix::fs::FileExt;
    let (_, f) = inherited_fd(PLAN_FD_ENV)?;
    Some(f.metadata().and_then(|m| {
        let mut bytes = vec![0; m.len() as usize];
        f.read_exact_at(&mut bytes, 0).map(|()| bytes)
    }))
}

/// The descriptor the environment variable `env` names, inherited from the launcher, owned from
/// here (closed when dropped); `None` when the variable is not set to a descriptor number.
fn inherited_fd(env: &str) -> Option<(i32, std::fs::File)> {
    use std::os::fd::FromRawFd;
    let fd: i32 = std::env::var(env).ok()?.parse().ok().filter(|fd| *fd >= 0)?;
    // SAFETY: the descriptor was inherited for this purpose and nothing else in this process
    // uses it; the File owns it from here and closes it.
    Some((fd, unsafe { std::fs::File::from_raw_fd(fd) }))
}

/// The run's secret: 16 random bytes, made by the launcher for each run and read once by each
/// agent from an inherited pipe (descriptor [`KEY_FD`], named by [`KEY_FD_ENV`]). It is in no
/// command line, no environment and no file: a process that knows only the prefix cannot seal a
/// sample. (A process of the same user that reads another's memory can; nothing short of
/// separate users stops that.)
#[derive(Clone, Copy, PartialEq, Eq)]
pub struct RunKey([u8; 16]);

impl std::fmt::Debug for RunKey {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str("RunKey(..)")
    }
}

impl RunKey {
    /// A fresh key from the kernel's random source.
    pub fn fresh() -> Result<Self, TransportError> {
        use std::io::Read;
        let mut k = [0u8; 16];
        std::fs::File::open("/dev/urandom")
            .and_then(|mut f| f.read_exact(&mut k))
            .map_err(|e| TransportError { what: "the run's key".into(), detail: format!("/dev/urandom: {e}") })?;
        Ok(Self(k))
    }

    /// The key's bytes (the launcher writes them into each agent's pipe).
    pub fn bytes(&self) -> [u8; 16] {
        self.0
    }

    /// The key this agent inherited: read from the descriptor [`KEY_FD_ENV`] names, which is then
    /// closed.
    fn inherited() -> Result<Self, TransportError> {
        use std::io::Read;
        let missing = |detail: String| TransportError { what: "the run's key".into(), detail };
        let (fd, mut f) = inherited_fd(KEY_FD_ENV)
            .ok_or_else(|| missing(format!("{KEY_FD_ENV} is not set: agents are started by `iziman run`")))?;
        let mut k = [0u8; 16];
        f.read_exact(&mut k).map_err(|e| missing(format!("descriptor {fd}: {e}")))?;
        Ok(Self(k))
    }

    /// The MAC of `w` (its `mac` field aside) on the service `channel`: of its message's bytes,
    /// the part of the body [`Wire::decode`] reads (all of it for an unknown kind).
    pub fn seal(&self, channel: u32, w: &Wire) -> [u64; 2] {
        use std::hash::Hasher;
        let mut h = SipHasher24::new_with_key(&self.0);
        h.write_u32(channel);
        h.write_u32(w.kind);
        h.write_u32(w.from);
        h.write_u64(w.seq);
        h.write(&w.body.as_bytes()[..w.message_len()]);
        let m = h.finish128();
        [m.h1, m.h2]
    }
}

/// The key of this process's run: the one the launcher installed, or else the inherited one.
static KEY: std::sync::Mutex<Option<RunKey>> = std::sync::Mutex::new(None);

/// Makes `key` the run's key in this process (the launcher, before it opens its transport).
pub fn install_key(key: RunKey) {
    *KEY.lock().unwrap_or_else(|e| e.into_inner()) = Some(key);
}

fn run_key() -> Result<RunKey, TransportError> {
    let mut k = KEY.lock().unwrap_or_else(|e| e.into_inner());
    match *k {
        Some(key) => Ok(key),
        None => {
            let key = RunKey::inherited()?;
            *k = Some(key);
            Ok(key)
        }
    }
}

/// The first sequence number of a sender: the monotonic clock in nanoseconds, so that a sender
/// started later (a restarted agent) always continues above its predecessor.
pub fn first_seq() -> u64 {
    let mut ts = libc::timespec { tv_sec: 0, tv_nsec: 0 };
    // SAFETY: clock_gettime writes the timespec it is given.
    unsafe {
        libc::clock_gettime(libc::CLOCK_MONOTONIC, &mut ts);
    }
    (ts.tv_sec as u64).saturating_mul(1_000_000_000).saturating_add(ts.tv_nsec as u64)
}

/// The service a seal is bound to: direction and slot.
fn channel(name: &str, slot: usize) -> u32 {
    let dir = if name == "in" { 1 } else { 2 };
    (dir << 16) | slot as u32
}

fn config(prefix: &str) -> Result<Config, TransportError> {
    route_logs();
    let mut config = Config::default();
    config.global.prefix = tr!(FileName::new(prefix.as_bytes()), format!("prefix {prefix:?}"))?;
    // iceoryx2 scans every node of the prefix for dead ones whenever a node is created or
    // dropped and whenever a service is opened: with nine processes opening five to thirty ports
    // each, most of a start and of a stop. A run frees what its dead left where it matters
    // instead: an agent whose open fails clears dead nodes and tries again
    // (`Transport::open_clearing_dead`), the launcher removes the run's files once every process
    // is gone, and the next run sweeps the files of a launcher that was killed.
    config.global.node.cleanup_dead_nodes_on_creation = false;
    config.global.node.cleanup_dead_nodes_on_destruction = false;
    config.global.service.cleanup_dead_nodes_on_open = false;
    // iceoryx2 writes a file for every node, service and port and syncs each to its disk: about
    // 200 `fsync`s a run, 0.4 ms each on this machine's ext4 `/tmp` (13 ms at worst). Under
    // `/dev/shm` (tmpfs) a sync costs nothing, and the files are gone at a reboot like the data
    // segments beside them.
    config.global.set_root_path(&tr!(Path::new(root().as_bytes()), format!("root {:?}", root()))?);
    config.defaults.publish_subscribe.subscriber_expired_connection_buffer = EXPIRED_CONNECTIONS;
    Ok(config)
}

/// iceoryx2's root (its node, service and port files and event sockets): in `/dev/shm`, beside
/// the data segments, instead of iceoryx2's default `/tmp/iceoryx2/`; one for each user,
/// `/dev/shm/iceoryx2-iziman-<uid>/`. It is its owner's alone (mode 0750), so a root shared by
/// every user, as until 2026-12-25, failed a second user's run while the first one's was on
/// ("node creation: InternalError").
pub fn root() -> &'static str {
    static ROOT: std::sync::OnceLock<String> = std::sync::OnceLock::new();
    // SAFETY: getuid(2) cannot fail.
    ROOT.get_or_init(|| format!("/dev/shm/iceoryx2-iziman-{}/", unsafe { libc::getuid() }))
}

/// The root every user's runs shared until 2026-12-25: removed like [`root`] once unused.
const SHARED_ROOT: &str = "/dev/shm/iceoryx2-iziman/";

/// Where a run's files are: `/dev/shm` (the data segments, and [`root`] within it), and
/// iceoryx2's default root, where runs of earlier versions left theirs.
const FILE_ROOTS: [&str; 2] = [SHARED_MEMORY_DIR, "/tmp/iceoryx2"];

/// How long [`RootLease::take_at`] looks for a moment when no clean-up holds the root (a look
/// every quarter of a millisecond) before it goes on without a lease. A clean-up holds it for a
/// few system calls, longer only if it is preempted meanwhile on a busy machine.
const LEASE_PATIENCE: Duration = Duration::from_secs(1);

/// A process's share of iceoryx2's root ([`root`]), held while it has a node ([`Transport`]
/// holds one): a shared `flock` on the root directory. The root and its `nodes/` and `services/`
/// are shared by every run, so a run cannot just remove them when it ends — another run may be
/// between creating them and writing its first file into them. [`remove_unused_root`] removes
/// them only under an exclusive lock, which no lease allows: the last run to leave leaves
/// `/dev/shm` as it found it.
#[derive(Debug)]
pub struct RootLease(Option<std::fs::File>);

impl RootLease {
    /// A lease on [`root`], creating it if need be.
    pub fn take() -> Result<Self, TransportError> {
        Self::take_at(std::path::Path::new(root()))
    }

    /// A lease on the directory `root`, creating it if need be. A clean-up holds the directory
    /// for a few system calls; should something else hold it for longer (another program of the
    /// same user), the process goes on without a lease: a root held that way is never removed,
    /// so there is nothing to guard against. A `root` that is not a directory of this user's that
    /// only it may write ([`foreign_root`]) is refused: another user who made it first could
    /// remove or replace the run's files in it.
    pub fn take_at(root: &std::path::Path) -> Result<Self, TransportError> {
        use std::os::unix::fs::DirBuilderExt;
        use std::os::unix::io::AsRawFd;
        // Named without a trailing `/`: `rm -r` of a link's name so written would empty the
        // directory it points to.
        let path = root.components().as_path().display();
        let refused = |detail: String| TransportError { what: format!("root {path}"), detail };
        let since = std::time::Instant::now();
        while since.elapsed() < LEASE_PATIENCE {
            let made = std::fs::DirBuilder::new().recursive(true).mode(0o750).create(root);
            if let Some(why) = foreign_root(root) {
                return Err(refused(format!("{why}: remove it (`rm -r {path}`) when no run of yours is going on")));
            }
            if let Err(e) = made {
                // A clean-up removing the root between `mkdir`'s "exists" and the look that it is
                // a directory makes the creation fail with "exists" (or a parent vanish, "not
                // found"): look again. Anything else (no permission, no space, a read-only
                // /dev/shm) will not pass, and iceoryx2 could not make its files there either.
                if !matches!(e.kind(), std::io::ErrorKind::AlreadyExists | std::io::ErrorKind::NotFound) {
                    return Err(refused(format!("cannot create it: {e}")));
                }
                std::thread::sleep(Duration::from_micros(250));
                continue;
            }
            // The root may be removed between its creation and the open, and a lease on a
            // directory removed between the open and the lock guards nothing: then look again.
            if let Ok(dir) = std::fs::File::open(root) {
                // SAFETY: flock on a descriptor this function owns.
                let locked = unsafe { libc::flock(dir.as_raw_fd(), libc::LOCK_SH | libc::LOCK_NB) } == 0;
                if locked && is_at(&dir, root) {
                    return Ok(Self(Some(dir)));
                }
            }
            std::thread::sleep(Duration::from_micros(250));
        }
        warn!(root = %root.display(), "iceoryx2's root held by another process: going on without a lease");
        Ok(Self(None))
    }

    /// Whether the lease is held.
    pub fn held(&self) -> bool {
        self.0.is_some()
    }
}

/// Why `root`, which exists, cannot be iceoryx2's root of this user's runs: it is not a
/// directory (a file, or a link another user may point anywhere), another user owns it, or
/// others than its owner may write in it. `None` when it is fit, or is not there.
fn foreign_root(root: &std::path::Path) -> Option<String> {
    use std::os::unix::fs::MetadataExt;
    // Without a trailing `/`, which would follow a link and make a file "not a directory".
    let m = std::fs::symlink_metadata(root.components().as_path()).ok()?;
    // SAFETY: getuid(2) cannot fail.
    let uid = unsafe { libc::getuid() };
    if m.file_type().is_symlink() {
        Some("it is a symbolic link, not a directory".into())
    } else if !m.is_dir() {
        Some("it is not a directory".into())
    } else if m.uid() != uid {
        Some(format!("it belongs to user {}, not to this user ({uid})", m.uid()))
    } else if m.mode() & 0o022 != 0 {
        Some(format!("others may write in it (mode {:o})", m.mode() & 0o7777))
    } else {
        None
    }
}

/// Whether the open directory `dir` is the one at `path` now.
fn is_at(dir: &std::fs::File, path: &std::path::Path) -> bool {
    use std::os::unix::fs::MetadataExt;
    match (dir.metadata(), std::fs::metadata(path)) {
        (Ok(a), Ok(b)) => a.dev() == b.dev() && a.ino() == b.ino(),
        _ => false,
    }
}

/// Removes [`root`] (and the root users shared before it) if no process holds a lease on it and
/// nothing is in it but empty directories
/// (its `nodes/`, the directories dead nodes left there, its `services/`): how many directories
/// it removed. Anything with a file in it stays, and so does everything while a lease is held.
pub fn remove_unused_root() -> usize {
    remove_unused_root_at(std::path::Path::new(root())) + remove_unused_root_at(std::path::Path::new(SHARED_ROOT))
}

/// [`remove_unused_root`] for the root `root`.
pub fn remove_unused_root_at(root: &std::path::Path) -> usize {
    use std::os::unix::io::AsRawFd;
    let Ok(dir) = std::fs::File::open(root) else { return 0 };
    // SAFETY: flock on a descriptor this function owns; the lock goes with it.
    if unsafe { libc::flock(dir.as_raw_fd(), libc::LOCK_EX | libc::LOCK_NB) } != 0 || !is_at(&dir, root) {
        return 0;
    }
    // No lease: no node is being created, so an empty node directory is a dead node's.
    let nodes = root.join("nodes");
    let mut removed = std::fs::read_dir(&nodes)
        .map(|entries| entries.flatten().filter(|e| std::fs::remove_dir(e.path()).is_ok()).count())
        .unwrap_or(0);
    // `rmdir` refuses a directory that is not empty.
    for d in [nodes, root.join("services"), root.to_path_buf()] {
        removed += std::fs::remove_dir(d).is_ok() as usize;
    }
    removed
}

fn service_name(name: &str) -> Result<ServiceName, TransportError> {
    tr!(ServiceName::new(name), format!("service name {name}"))
}

/// A node of one run.
pub struct Transport {
    node: Node<Ipc>,
    slot: usize,
    seq: u64,
    key: RunKey,
    /// Dropped after the node (fields drop in order).
    _root: RootLease,
}

impl std::fmt::Debug for Transport {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "Transport {{ slot: {} }}", self.slot)
    }
}

/// A publisher of [`Wire`] samples on one service; it seals what it sends.
pub struct Pub {
    publisher: Publisher<Ipc, Wire, ()>,
    key: RunKey,
    channel: u32,
}
type Sub = Subscriber<Ipc, Wire, ()>;
/// A notifier of one slot's wake-up.
pub type Waker = Notifier<Ipc>;

/// Sends to one slot: its `in` publisher (or, for the launcher's slot, nothing) and its wake-up.
pub struct Outlet {
    publisher: Option<Pub>,
    notifier: Notifier<Ipc>,
}

/// Receives from one service, admitting only sealed samples of its senders in order.
pub struct Inlet {
    subscriber: Sub,
    key: RunKey,
    channel: u32,
    /// The service's name, for traces.
    service: String,
    /// Who may write to it, with the last sequence number admitted from each.
    senders: Vec<(u32, std::cell::Cell<u64>)>,
    refused: std::cell::Cell<u64>,
}

/// Why a sample was refused.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Refusal {
    /// Not sealed with the run's key (or altered since).
    Unsealed,
    /// Sealed, but its sender may not write to this service.
    WrongSender,
    /// A sequence number not above the last one admitted from its sender: a replay.
    Replayed,
}

impl Refusal {
    /// The reason as traced.
    pub fn name(self) -> &'static str {
        match self {
            Self::Unsealed => "not sealed with the run's key",
            Self::WrongSender => "a sender that may not write to this service",
            Self::Replayed => "a replayed or out-of-order sequence number",
        }
    }
}

/// Wakes this process.
pub struct Wakeup {
    listener: Listener<Ipc>,
}

/// iceoryx2's own log lines, into `tracing` (target `iceoryx2`) instead of its console logger
/// on stderr: a peer that died mid-run makes it log "Unable to establish connection …" and such,
/// which the runtime already handles and reports in its own words. Its errors go into the run's
/// trace files (at info), its warnings at debug; `--log iceoryx2=debug` shows them on stderr.
struct ToTracing;

impl iceoryx2_log::Log for ToTracing {
    fn log(&self, level: iceoryx2_log::LogLevel, origin: std::fmt::Arguments, message: std::fmt::Arguments) {
        use iceoryx2_log::LogLevel as L;
        match level {
            L::Error | L::Fatal => tracing::info!(target: "iceoryx2", origin = %origin, "{message}"),
            _ => tracing::debug!(target: "iceoryx2", origin = %origin, "{message}"),
        }
    }
}

static TO_TRACING: ToTracing = ToTracing;

/// Installs [`ToTracing`] once per process (before the first node).
fn route_logs() {
    static ONCE: std::sync::Once = std::sync::Once::new();
    ONCE.call_once(|| {
        iceoryx2::prelude::set_logger(&TO_TRACING);
        iceoryx2::prelude::set_log_level(iceoryx2::prelude::LogLevel::Warn);
    });
}

impl Transport {
    /// Opens a node for `slot` in the run with this prefix. Signals are left to the process.
    pub fn new(prefix: &str, slot: usize, name: &str) -> Result<Self, TransportError> {
        route_logs();
        raise_open_files();
        explain_bus_errors(slot == LAUNCHER);
        // The key first: an agent that has none (not started by `iziman run`) creates nothing.
        let key = run_key()?;
        let config = config(prefix)?;
        let root = RootLease::take()?;
        let node_name = tr!(NodeName::new(name), format!("node name {name}"))?;
        let node = tr!(
            NodeBuilder::new()
                .config(&config)
                .name(&node_name)
                .signal_handling_mode(SignalHandlingMode::Disabled)
                .create::<Ipc>(),
            "node creation"
        )?;
        Ok(Self { node, slot, seq: first_seq(), key, _root: root })
    }

    /// Creates every service of a run whose agents have these slots (the launcher, before any
    /// agent starts): `in` and `out` for each agent slot, a wake-up for each slot and the
    /// launcher. Agents only open them; the services live as long as the returned value.
    pub fn create_services(&self, agent_slots: &[usize]) -> Result<Services, TransportError> {
        let mut pubsub = Vec::new();
        let mut events = Vec::new();
        for &slot in agent_slots {
            // The coordinator's own `in` has one writer, the launcher.
            let inward = if slot == COORDINATOR { 1 } else { IN_PUBLISHERS };
            for (dir, publishers) in [("in", inward), ("out", OUT_PUBLISHERS)] {
                let name = format!("iziman/{dir}/{slot}");
                // The coordinator's `out` carries the journal: its one reader is the launcher, and
                // it never overflows — a full buffer (the launcher paused) makes the coordinator
                // wait until there is room (iceoryx2's default back-pressure, retry until
                // delivered) instead of overwriting a record.
                let journal = is_journal(dir, slot);
                pubsub.push(tr!(
                    self.node
                        .service_builder(&service_name(&name)?)
                        .publish_subscribe::<Wire>()
                        .max_publishers(publishers)
                        .max_subscribers(if journal { 1 } else { MAX_SUBSCRIBERS })
                        .max_nodes(MAX_NODES)
                        .subscriber_max_buffer_size(buffer_of(dir, slot))
                        .history_size(0)
                        .enable_safe_overflow(!journal)
                        .create(),
                    format!("service {name}")
                )?);
            }
        }
        for slot in agent_slots.iter().copied().chain([LAUNCHER]) {
            let name = format!("iziman/ev/{slot}");
            events.push(tr!(
                self.node
                    .service_builder(&service_name(&name)?)
                    .event()
                    .max_notifiers(MAX_NOTIFIERS)
                    .max_listeners(MAX_LISTENERS)
                    .max_nodes(MAX_NODES)
                    .create(),
                format!("service {name}")
            )?);
        }
        Ok(Services { _pubsub: pubsub, _events: events })
    }

    /// This process's slot.
    pub fn slot(&self) -> usize {
        self.slot
    }

    /// Opens a service the launcher created (an agent never creates one).
    fn pubsub(
        &self,
        name: &str,
    ) -> Result<iceoryx2::service::port_factory::publish_subscribe::PortFactory<Ipc, Wire, ()>, TransportError> {
        tr!(
            self.node.service_builder(&service_name(name)?).publish_subscribe::<Wire>().open(),
            format!("service {name}")
        )
    }

    fn event(&self, slot: usize) -> Result<iceoryx2::service::port_factory::event::PortFactory<Ipc>, TransportError> {
        let name = format!("iziman/ev/{slot}");
        tr!(self.node.service_builder(&service_name(&name)?).event().open(), format!("service {name}"))
    }

    /// A publisher on `iziman/<dir>/<slot>` (`dir` is `in` or `out`). Agents use [`Self::outlet`]
    /// and [`Self::own_outlet`]; any process of the user could ask for another (the rogue-process
    /// test does): the services' publisher limits and the inlets' seals decide what comes of it.
    pub fn publisher(&self, dir: &str, slot: usize) -> Result<Pub, TransportError> {
        let name = format!("iziman/{dir}/{slot}");
        let publisher = self.pubsub(&name)?.publisher_builder().create().map_err(|e| {
            let full = matches!(e, PublisherCreateError::ExceedsMaxSupportedPublishers);
            taken(err(format!("publisher on {name}"))(&e), full)
        })?;
        Ok(Pub { publisher, key: self.key, channel: channel(dir, slot) })
    }

    /// A subscriber on `iziman/<dir>/<slot>` that admits `senders`.
    fn subscriber(&self, dir: &str, slot: usize, senders: &[usize]) -> Result<Inlet, TransportError> {
        let name = format!("iziman/{dir}/{slot}");
        let subscriber =
            self.pubsub(&name)?.subscriber_builder().buffer_size(buffer_of(dir, slot)).create().map_err(|e| {
                let full = matches!(e, SubscriberCreateError::ExceedsMaxSupportedSubscribers);
                taken(err(format!("subscriber on {name}"))(&e), full)
            })?;
        Ok(Inlet {
            subscriber,
            key: self.key,
            channel: channel(dir, slot),
            service: name,
            senders: senders.iter().map(|&s| (s as u32, std::cell::Cell::new(0))).collect(),
            refused: std::cell::Cell::new(0),
        })
    }

    /// A sender to `slot`: its `in` service (for agent slots) and its wake-up.
    pub fn outlet(&self, slot: usize) -> Result<Outlet, TransportError> {
        let publisher = if slot != LAUNCHER { Some(self.publisher("in", slot)?) } else { None };
        let notifier = tr!(self.event(slot)?.notifier_builder().create(), "notifier")?;
        Ok(Outlet { publisher, notifier })
    }

    /// This process's own `out` publisher.
    pub fn own_outlet(&self) -> Result<Pub, TransportError> {
        self.publisher("out", self.slot)
    }

    /// A notifier of `slot`'s wake-up.
    pub fn notifier(&self, slot: usize) -> Result<Notifier<Ipc>, TransportError> {
        tr!(self.event(slot)?.notifier_builder().create(), "notifier")
    }

    /// A receiver of `slot`'s `out` service: only `slot` may write there.
    pub fn inlet(&self, slot: usize) -> Result<Inlet, TransportError> {
        self.subscriber("out", slot, &[slot])
    }

    /// A receiver of this process's own `in` service: the coordinator and the launcher write
    /// there (the coordinator's own, only the launcher).
    pub fn own_inlet(&self) -> Result<Inlet, TransportError> {
        let senders: &[usize] = if self.slot == COORDINATOR { &[LAUNCHER] } else { &[COORDINATOR, LAUNCHER] };
        self.subscriber("in", self.slot, senders)
    }

    /// This process's wake-up listener.
    pub fn wakeup(&self) -> Result<Wakeup, TransportError> {
        Ok(Wakeup { listener: tr!(self.event(self.slot)?.listener_builder().create(), "listener")? })
    }

    /// The next sequence number of this process.
    pub fn next_seq(&mut self) -> u64 {
        self.seq += 1;
        self.seq
    }

    /// Removes what dead processes of this run left behind (their ports and node files).
    pub fn cleanup_dead(&self) {
        let _ = self.node.try_cleanup_dead_nodes();
    }

    /// Opens ports with `open`; if that fails, frees what dead processes left (a restarted
    /// agent's predecessor may still hold its ports) and tries once more. A first start has
    /// nothing in the way and skips the scan of every node.
    pub fn open_clearing_dead<T>(
        &self,
        open: impl Fn(&Self) -> Result<T, TransportError>,
    ) -> Result<T, TransportError> {
        open(self).or_else(|_| {
            self.cleanup_dead();
            open(self)
        })
    }
}

impl Pub {
    /// `w` sealed for this publisher's service.
    pub fn seal(&self, mut w: Wire) -> Wire {
        w.mac = self.key.seal(self.channel, &w);
        w
    }

    /// Sends `w` exactly as it is (sealed or not) and wakes every notifier: fault injection and
    /// the tests of the seal; everything else goes through [`publish`].
    pub fn send_raw(&self, w: Wire, wake: &[&Notifier<Ipc>]) -> Result<(), TransportError> {
        let sample = tr!(self.publisher.loan_uninit(), "loan")?;
        tr!(sample.write_payload(w).send(), "send")?;
        for n in wake {
            tr!(n.notify(), "notify")?;
        }
        Ok(())
    }
}

/// Publishes a sealed sample of an unknown kind (fault injection: receivers must drop it).
pub fn publish_unknown(publisher: &Pub, wake: &[&Notifier<Ipc>], from: usize, seq: u64) -> Result<(), TransportError> {
    let mut w = Wire::new(from, seq, &Msg::Control(Control::new(ControlKind::Stop, 0, 0)));
    w.kind = 0xDEAD;
    publisher.send_raw(publisher.seal(w), wake)
}

/// Publishes `msg` with `publisher` as `from`, sealed, then wakes every notifier.
pub fn publish(
    publisher: &Pub,
    wake: &[&Notifier<Ipc>],
    from: usize,
    seq: u64,
    msg: &Msg,
) -> Result<(), TransportError> {
    publisher.send_raw(publisher.seal(Wire::new(from, seq, msg)), wake)
}

impl Outlet {
    /// Sends `msg` to this outlet's slot and wakes it.
    pub fn send(&self, from: usize, seq: u64, msg: &Msg) -> Result<(), TransportError> {
        match &self.publisher {
            Some(p) => publish(p, &[&self.notifier], from, seq, msg),
            None => self.wake(),
        }
    }

    /// Sends `msg` without waking the slot: it reads it with the next message that does (the
    /// order of one sender's messages is kept).
    pub fn post(&self, from: usize, seq: u64, msg: &Msg) -> Result<(), TransportError> {
        match &self.publisher {
            Some(p) => publish(p, &[], from, seq, msg),
            None => Ok(()),
        }
    }

    /// Only wakes this outlet's slot.
    pub fn wake(&self) -> Result<(), TransportError> {
        tr!(self.notifier.notify(), "notify").map(|_| ())
    }
}

/// Refusals of one inlet traced one by one; past this, every thousandth.
const TRACED_REFUSALS: u64 = 100;

impl Inlet {
    /// The next admitted sample, if any: sealed with the run's key on this service, from one of
    /// its senders, with a sequence number above the last admitted from that sender. Anything
    /// else is refused ([`Inlet::refused`]) and traced.
    pub fn receive(&self) -> Result<Option<Wire>, TransportError> {
        loop {
            let Some(sample) = tr!(self.subscriber.receive(), "receive")? else { return Ok(None) };
            let w = *sample;
            match self.admit(&w) {
                Ok(()) => return Ok(Some(w)),
                Err(why) => self.refuse(&w, why),
            }
        }
    }

    fn admit(&self, w: &Wire) -> Result<(), Refusal> {
        if self.key.seal(self.channel, w) != w.mac {
            return Err(Refusal::Unsealed);
        }
        let (_, last) = self.senders.iter().find(|(s, _)| *s == w.from).ok_or(Refusal::WrongSender)?;
        if w.seq <= last.get() {
            return Err(Refusal::Replayed);
        }
        last.set(w.seq);
        Ok(())
    }

    fn refuse(&self, w: &Wire, why: Refusal) {
        let n = self.refused.get() + 1;
        self.refused.set(n);
        let (service, reason) = (self.service.as_str(), why.name());
        if n == 1 {
            warn!(target: "iziman::hierarchy", service, from = w.from, kind = w.kind, reason, refused = n, "message refused");
        } else if n <= TRACED_REFUSALS || n.is_multiple_of(1000) {
            info!(target: "iziman::hierarchy", service, from = w.from, kind = w.kind, reason, refused = n, "message refused");
        }
    }

    /// How many samples this inlet refused.
    pub fn refused(&self) -> u64 {
        self.refused.get()
    }
}

/// The services of a run, created by the launcher; they go when this is dropped (and every
/// port on them is closed).
pub struct Services {
    _pubsub: Vec<iceoryx2::service::port_factory::publish_subscribe::PortFactory<Ipc, Wire, ()>>,
    _events: Vec<iceoryx2::service::port_factory::event::PortFactory<Ipc>>,
}

impl Wakeup {
    /// Blocks until woken or `timeout`, then drains every pending wake-up (so the next wait does
    /// not return at once). Returns whether anything woke it.
    ///
    /// A signal that interrupts the wait (SIGSTOP and SIGCONT from a debugger, a shell's job
    /// control or a busy host) is a spurious wake-up, not an error: it returns `true`, and the
    /// caller drains its inbox and waits again.
    pub fn wait(&self, timeout: Duration) -> Result<bool, TransportError> {
        // What the file trace holds is written before the process sleeps.
        crate::runtime::trace::flush();
        let n = match self.listener.timed_wait(|_| {}, timeout) {
            Ok(n) => n,
            Err(ListenerWaitError::InterruptSignal) => return Ok(true),
            Err(e) => return Err(err("wait")(&e)),
        };
        let more = match self.listener.try_wait(|_| {}) {
            Ok(n) => n,
            Err(ListenerWaitError::InterruptSignal) => 0,
            Err(e) => return Err(err("drain")(&e)),
        };
        Ok(n + more > 0)
    }
}

/// Removes every file of the run with this prefix from `/dev/shm` (iceoryx2's [`root`] within
/// it) and from iceoryx2's default root, and the directories of the run's nodes under `nodes/`
/// that this leaves empty (a node dropped in order removes its own; the agents stopped by the
/// launcher leave theirs, `host::exit_leaving_ports`); then [`root`] itself if no process of
/// any run holds a lease on it ([`remove_unused_root`]). Call it only when no process of the run
/// is alive.
pub fn cleanup_prefix(prefix: &str) -> usize {
    let files: usize = FILE_ROOTS.iter().map(|root| remove_run_files(std::path::Path::new(root), prefix)).sum();
    files + remove_unused_root()
}

/// [`cleanup_prefix`] under one root: how many files and directories it removed.
fn remove_run_files(dir: &std::path::Path, prefix: &str) -> usize {
    let Ok(entries) = std::fs::read_dir(dir) else { return 0 };
    let mut removed = 0;
    for e in entries.flatten() {
        let path = e.path();
        let name = e.file_name().to_string_lossy().to_string();
        let is_dir = e.file_type().map(|t| t.is_dir()).unwrap_or(false);
        if name.starts_with(prefix) {
            let ok = if is_dir { std::fs::remove_dir_all(&path).is_ok() } else { std::fs::remove_file(&path).is_ok() };
            removed += ok as usize;
        } else if is_dir {
            let inside = remove_run_files(&path, prefix);
            // A node's directory that held files of this run and holds nothing now (`rmdir`
            // refuses one that is not empty; the shared `nodes/` goes only with the root, `remove_unused_root`).
            let emptied =
                inside > 0 && dir.file_name().is_some_and(|d| d == "nodes") && std::fs::remove_dir(&path).is_ok();
            removed += inside + emptied as usize;
        }
    }
    removed
}

/// Files of this run still present (for tests and the launcher's final check).
pub fn leftovers(prefix: &str) -> Vec<std::path::PathBuf> {
    fn walk(dir: &std::path::Path, prefix: &str, out: &mut Vec<std::path::PathBuf>) {
        let Ok(entries) = std::fs::read_dir(dir) else { return };
        for e in entries.flatten() {
            let path = e.path();
            if e.file_name().to_string_lossy().starts_with(prefix) {
                out.push(path);
            } else if e.file_type().map(|t| t.is_dir()).unwrap_or(false) {
                walk(&path, prefix, out);
            }
        }
    }
    let mut out = Vec::new();
    for root in FILE_ROOTS {
        walk(std::path::Path::new(root), prefix, &mut out);
    }
    out
}

/// Removes the files of earlier runs whose launcher is dead (a launcher killed with SIGKILL
/// cannot clean up after itself; its agents die with it, and the next run sweeps up). A prefix
/// is `iziman_<launcher pid in hex>_<time>_`; a run whose pid is alive is left alone.
pub fn cleanup_stale_runs() -> usize {
    let mut prefixes = std::collections::BTreeSet::new();
    for root in FILE_ROOTS {
        collect_prefixes(std::path::Path::new(root), &mut prefixes);
    }
    let mut removed = 0;
    for (prefix, pid) in prefixes {
        if crate::rundir::process_gone(pid as i32) {
            removed += cleanup_prefix(&prefix);
        }
    }
    let min_age = std::time::Duration::from_secs(10);
    removed
        + sweep_empty_node_dirs(&std::path::Path::new(root()).join("nodes"), min_age)
        + sweep_empty_node_dirs(std::path::Path::new("/tmp/iceoryx2/nodes"), min_age)
}

/// Removes the empty directories a dead node leaves under iceoryx2's `nodes/` (its files are
/// gone with the node; the directory is not). A directory younger than `min_age` is left alone:
/// a node being created this moment has an empty directory too. `rmdir` refuses anything that
/// is not empty, so a live node is never touched.
pub fn sweep_empty_node_dirs(nodes: &std::path::Path, min_age: std::time::Duration) -> usize {
    let Ok(entries) = std::fs::read_dir(nodes) else { return 0 };
    let now = std::time::SystemTime::now();
    let mut removed = 0;
    for e in entries.flatten() {
        let old = e
            .metadata()
            .ok()
            .filter(|m| m.is_dir())
            .and_then(|m| m.modified().ok())
            .and_then(|t| now.duration_since(t).ok())
            .is_some_and(|age| age >= min_age);
        if old && std::fs::remove_dir(e.path()).is_ok() {
            removed += 1;
        }
    }
    removed
}

fn collect_prefixes(dir: &std::path::Path, out: &mut std::collections::BTreeSet<(String, u32)>) {
    let Ok(entries) = std::fs::read_dir(dir) else { return };
    for e in entries.flatten() {
        let name = e.file_name().to_string_lossy().to_string();
        if let Some(rest) = name.strip_prefix("iziman_") {
            let mut parts = rest.splitn(3, '_');
            if let (Some(pid), Some(time), Some(_)) = (parts.next(), parts.next(), parts.next())
                && let Ok(n) = u32::from_str_radix(pid, 16)
            {
                out.insert((format!("iziman_{pid}_{time}_"), n));
            }
        } else if e.file_type().map(|t| t.is_dir()).unwrap_or(false) {
            collect_prefixes(&e.path(), out);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::gait::{Goal, Phase};
    use crate::model::joint::{Pose, Side, Vec3};
    use crate::model::objective::Task;
    use proptest::prelude::*;

    /// A run's files go wherever they are, and so do its nodes' directories once they are empty;
    /// another run's files, a node directory holding another's, and the shared directories stay.
    #[test]
    fn a_runs_clean_up_removes_its_files_and_its_emptied_node_directories() {
        let root = std::env::temp_dir().join(format!("iziman-cleanup-test-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&root);
        let file = |p: &str| {
            let p = root.join(p);
            std::fs::create_dir_all(p.parent().unwrap()).unwrap();
            std::fs::write(p, b"x").unwrap();
        };
        file("mine_data");
        file("nodes/1/mine_node");
        file("nodes/1/mine_port_tag");
        file("nodes/2/mine_node");
        file("nodes/2/theirs_node");
        file("nodes/3/theirs_node");
        file("services/mine_service");
        file("services/theirs_service");
        std::fs::create_dir_all(root.join("nodes/4")).unwrap();
        assert_eq!(remove_run_files(&root, "mine_"), 6, "five files and one directory");
        let left = |p: &str| root.join(p).exists();
        assert!(!left("mine_data") && !left("nodes/1") && !left("nodes/2/mine_node") && !left("services/mine_service"));
        assert!(left("nodes/2/theirs_node") && left("nodes/3/theirs_node") && left("services/theirs_service"));
        assert!(left("nodes/4"), "an empty directory that held none of the run's files is not the run's");
        std::fs::remove_dir_all(&root).unwrap();
    }

    #[test]
    fn a_run_prefix_is_recognised_and_nothing_wider() {
        assert!(is_run_prefix(&new_prefix()));
        assert!(is_run_prefix("iziman_1a2b_ff00_"));
        for bad in [
            "",
            "iziman_",
            "iziman__",
            "iziman_1a2b_",
            "iziman_1a2b_ff00",
            "iziman_1a2b_ff00_x_",
            "iziman_zz_1_",
            "x_1_2_",
        ] {
            assert!(!is_run_prefix(bad), "{bad:?}");
        }
    }

    fn coords() -> impl Strategy<Value = [[f64; 2]; 6]> {
        proptest::array::uniform6(proptest::array::uniform2(-10.0f64..10.0))
    }

    fn task(frame: u32, ctx: [[f64; 2]; 6], c: [[f64; 2]; 6]) -> Task {
        Task {
            frame,
            step: 1,
            phase: Phase::Single,
            goal: Goal::Swing,
            root: Side::Left,
            root_ankle: Vec3::new(0.1, 0.2, 0.3),
            other_ankle: Vec3::zeros(),
            target: Vec3::new(1.0, 2.0, 3.0),
            memory: Pose { q: ctx },
            velocity_scale: c,
            com_history: [Vec3::new(0.5, 0.0, 0.2); 2],
            memory_prev: Pose::default(),
        }
    }

    proptest! {
        /// A command and a command request come out of a wire sample, and out of the JSON the
        /// harness records, as they went in.
        #[test]
        fn commands_round_trip(frame in any::<u32>(), attempt in any::<u32>(), mask in any::<u8>(),
                               controller in any::<u8>(), c in coords(), ctx in coords()) {
            let cmd = Msg::Command(Command { frame, attempt, controller, mask, reserved: [0; 6], coords: c });
            prop_assert_eq!(Wire::new(9, 1, &cmd).decode(), Some(cmd));
            let json = serde_json::to_string(&cmd).unwrap();
            prop_assert_eq!(serde_json::from_str::<Msg>(&json).unwrap(), cmd);
            let req = Msg::Request(CommandRequest {
                task: FrameTask::new(&task(frame, ctx, c), attempt), controller, claims: mask, active: !mask,
                reserved: [0; 5], context: ctx,
            });
            prop_assert_eq!(Wire::new(7, 2, &req).decode(), Some(req));
            let json = serde_json::to_string(&req).unwrap();
            prop_assert_eq!(serde_json::from_str::<Msg>(&json).unwrap(), req);
        }

        /// Every message type of the table comes back as it went in, with the sender and the
        /// sequence number, and with a kind of its own.
        #[test]
        fn every_variant_round_trips(frame in any::<u32>(), attempt in any::<u32>(), c in coords(), x in -1e3f64..1e3) {
            let ft = FrameTask::new(&task(frame, c, c), attempt);
            let all = [
                Msg::Task(ft),
                Msg::Search(SearchRequest { frame, attempt, round: 2, joint: 3, reserved: [0; 3], context: c }),
                Msg::Reply(SearchReply {
                    frame, attempt, round: 1, joint: 4, reserved: [0; 3], best: [x, -x], fitness: x, evaluations: 7,
                    iterations: 5, reserved2: 0, velocity_rms: [x, x],
                }),
                Msg::Proposal(Proposal { frame, attempt, candidate: 1, reserved: 0, coords: c, nonce: 9, digest: 11 }),
                Msg::Verdict(Verdict {
                    frame, attempt, candidate: 2, reason: 3, joint: 1, reserved: [0; 2], value: x, margin: -x,
                    fitness: x, com: [x, 0.0, 1.0], nonce: 9, digest: 11,
                }),
                Msg::Control(Control::new(ControlKind::Journal, 7, frame as u64)),
                Msg::Record(Record {
                    task: ft, coords: c, rms: c, support: 2, held: 1, reserved: [0; 6], vetoes: [frame; 10],
                    iterations: 3, evaluations: 4, rounds: 5,
                }),
                Msg::Request(CommandRequest { task: ft, controller: 1, claims: 3, active: 7, reserved: [0; 5], context: c }),
                Msg::Command(Command { frame, attempt, controller: 0, mask: 5, reserved: [0; 6], coords: c }),
            ];
            let mut kinds = std::collections::BTreeSet::new();
            for (seq, m) in all.iter().enumerate() {
                let w = Wire::new(seq, seq as u64, m);
                prop_assert!(kinds.insert(w.kind));
                prop_assert_eq!((w.from, w.seq), (seq as u32, seq as u64));
                prop_assert_eq!(w.decode(), Some(*m));
            }
        }

        /// Any bytes at all decode, for every kind, to some message or to nothing: never a panic.
        /// Kind 6 (the retired commit) is unknown like any kind outside the table.
        #[test]
        fn any_bytes_decode(kind in 0u32..12, words in proptest::collection::vec(any::<u64>(), BODY_WORDS)) {
            let mut w = Wire::new(0, 0, &Msg::Control(Control::new(ControlKind::Stop, 0, 0)));
            w.kind = kind;
            w.body.copy_from_slice(&words);
            prop_assert_eq!(w.decode().is_some(), (1..=10).contains(&kind) && kind != 6);
        }
    }

    /// An inlet admits only sealed samples of its own senders, each once and in order; the rest
    /// it refuses and counts. A second publisher on a service with one is refused by iceoryx2.
    #[test]
    fn an_inlet_admits_only_sealed_samples_of_its_senders_in_order() {
        let prefix = format!("{}seal_", new_prefix());
        install_key(RunKey::fresh().unwrap());
        let t = Transport::new(&prefix, LAUNCHER, "seal-test").unwrap();
        let services = t.create_services(&[2]).unwrap();
        let owner = Transport::new(&prefix, 2, "owner").unwrap();
        let (out, inlet) = (owner.own_outlet().unwrap(), t.inlet(2).unwrap());
        assert!(t.publisher("out", 2).is_err(), "a second publisher on an `out` service");
        let msg = Msg::Control(Control::new(ControlKind::Hello, 2, 0));
        let sealed = out.seal(Wire::new(2, 10, &msg));
        let foreign = {
            let mut w = Wire::new(2, 12, &msg);
            w.mac = RunKey([7; 16]).seal(out.channel, &w);
            w
        };
        for w in [
            Wire::new(2, 11, &msg),           // no seal
            foreign,                          // another key's seal
            out.seal(Wire::new(3, 13, &msg)), // another slot
            {
                let mut w = out.seal(Wire::new(2, 14, &msg));
                w.body[0] ^= 1; // altered after sealing
                w
            },
            sealed,
        ] {
            out.send_raw(w, &[]).unwrap();
        }
        out.send_raw(sealed, &[]).unwrap(); // replayed
        out.send_raw(out.seal(Wire::new(2, 9, &msg)), &[]).unwrap(); // older
        let got = inlet.receive().unwrap().expect("the sealed sample");
        assert_eq!((got.from, got.seq, got.decode()), (2, 10, Some(msg)));
        assert!(inlet.receive().unwrap().is_none());
        assert_eq!(inlet.refused(), 6);
        drop((out, inlet, owner, services, t));
        cleanup_prefix(&prefix);
    }

    /// A port another process took first is refused to its owner with why: the error says the
    /// service's ports are taken by another process, for publishers and subscribers alike; a port
    /// refused for another reason does not say so.
    #[test]
    fn a_port_taken_first_by_another_process_is_refused_with_why() {
        let prefix = format!("{}taken_", new_prefix());
        install_key(RunKey::fresh().unwrap());
        let t = Transport::new(&prefix, LAUNCHER, "taken-test").unwrap();
        let services = t.create_services(&[2]).unwrap();
        let intruder = Transport::new(&prefix, LAUNCHER, "intruder").unwrap();
        let held = intruder.publisher("out", 2).unwrap();
        let listening: Vec<Inlet> = (0..MAX_SUBSCRIBERS).map(|_| intruder.subscriber("in", 2, &[]).unwrap()).collect();
        let owner = Transport::new(&prefix, 2, "owner").unwrap();
        let why = "another process of this user opened the run's services";
        let out = owner.own_outlet().err().expect("the owner's publisher, taken").to_string();
        assert!(out.contains("publisher on iziman/out/2") && out.contains(why), "{out}");
        let inlet = owner.own_inlet().err().expect("the owner's subscriber, taken").to_string();
        assert!(inlet.contains("subscriber on iziman/in/2") && inlet.contains(why), "{inlet}");
        let missing = owner.publisher("out", 5).err().expect("no such service").to_string();
        assert!(!missing.contains(why), "{missing}");
        drop((held, listening, owner, intruder, services, t));
        cleanup_prefix(&prefix);
    }

    /// The seal covers exactly the bytes a sample's decoding reads: a byte changed in the message
    /// changes the seal, one changed past its end (where nothing is read) does not, and decoding
    /// gives the same message.
    #[test]
    fn the_seal_covers_what_is_decoded() {
        let key = RunKey([3; 16]);
        let msgs = [
            Msg::Control(Control::new(ControlKind::Journal, 7, 42)),
            Msg::Search(SearchRequest {
                frame: 5,
                attempt: 1,
                round: 0,
                joint: 2,
                reserved: [0; 3],
                context: [[0.25; 2]; 6],
            }),
        ];
        for msg in msgs {
            let w = Wire::new(2, 10, &msg);
            let len = w.message_len();
            assert!(len < BODY_WORDS * 8);
            let (mut inside, mut past) = (w, w);
            inside.body.as_mut_bytes()[len - 1] ^= 1;
            past.body.as_mut_bytes()[len] ^= 1;
            assert_ne!(key.seal(1, &inside), key.seal(1, &w));
            assert_eq!(key.seal(1, &past), key.seal(1, &w));
            assert_eq!(past.decode(), Some(msg));
        }
        let mut unknown = Wire::new(2, 10, &msgs[0]);
        unknown.kind = 0xDEAD;
        assert_eq!(unknown.message_len(), BODY_WORDS * 8, "an unknown kind is sealed whole");
    }

    #[test]
    fn an_unknown_kind_decodes_to_nothing() {
        let mut w = Wire::new(0, 0, &Msg::Control(Control::new(ControlKind::Stop, 0, 0)));
        w.kind = 0xDEAD;
        assert_eq!(w.decode(), None);
    }

    #[test]
    fn only_old_empty_node_directories_are_swept() {
        let root = tempfile::tempdir().unwrap();
        let (old, full, young) = (root.path().join("old"), root.path().join("full"), root.path().join("young"));
        for d in [&old, &full, &young] {
            std::fs::create_dir(d).unwrap();
        }
        std::fs::write(full.join("node"), b"alive").unwrap();
        let past = std::time::SystemTime::now() - std::time::Duration::from_secs(60);
        for d in [&old, &full] {
            std::fs::File::open(d).unwrap().set_modified(past).unwrap();
        }
        assert_eq!(sweep_empty_node_dirs(root.path(), std::time::Duration::from_secs(10)), 1);
        assert!(!old.exists() && full.exists() && young.exists());
    }

    #[test]
    fn the_root_goes_only_when_no_lease_holds_it_and_nothing_is_in_it() {
        let tmp = tempfile::tempdir().unwrap();
        let root = tmp.path().join("root");
        let lease = RootLease::take_at(&root).unwrap();
        assert!(lease.held() && root.is_dir());
        let (nodes, services) = (root.join("nodes"), root.join("services"));
        for d in [nodes.join("dead"), nodes.join("live"), services.clone()] {
            std::fs::create_dir_all(d).unwrap();
        }
        std::fs::write(nodes.join("live").join("node"), b"alive").unwrap();
        // A lease held: nothing is touched, not even the dead node's empty directory.
        assert_eq!(remove_unused_root_at(&root), 0);
        assert!(nodes.join("dead").is_dir());
        drop(lease);
        // No lease, a file left: only the empty directories around it go.
        assert_eq!(remove_unused_root_at(&root), 2);
        assert!(!nodes.join("dead").exists() && !services.exists() && nodes.join("live").join("node").exists());
        std::fs::remove_dir_all(nodes.join("live")).unwrap();
        std::fs::create_dir(&services).unwrap();
        // Nothing left in it: the root goes, with its nodes/ and services/.
        assert_eq!(remove_unused_root_at(&root), 3);
        assert!(!root.exists());
        assert_eq!(remove_unused_root_at(&root), 0);
    }

    /// A root that is a file, a link or a directory others may write in is refused at once,
    /// naming it and why, instead of iceoryx2 failing later with an internal error; so is one
    /// that cannot be made.
    #[test]
    fn a_root_that_is_not_this_users_own_directory_is_refused() {
        use std::os::unix::fs::PermissionsExt;
        let tmp = tempfile::tempdir().unwrap();
        let file = tmp.path().join("file");
        std::fs::write(&file, b"").unwrap();
        let link = tmp.path().join("link");
        std::os::unix::fs::symlink(tmp.path(), &link).unwrap();
        let open = tmp.path().join("open");
        std::fs::create_dir(&open).unwrap();
        std::fs::set_permissions(&open, std::fs::Permissions::from_mode(0o777)).unwrap();
        for (root, why) in [(&file, "it is not a directory"), (&link, "symbolic link"), (&open, "mode 777")] {
            // As `root()` names it, with a trailing `/`.
            let root = &std::path::PathBuf::from(format!("{}/", root.display()));
            let since = std::time::Instant::now();
            let e = RootLease::take_at(root).expect_err("a foreign root");
            assert!(since.elapsed() < LEASE_PATIENCE, "refused only after waiting");
            let text = e.to_string();
            let named = format!("`rm -r {}`", root.components().as_path().display());
            assert!(text.contains(&named) && text.contains(why), "{text}");
        }
        // One that cannot be made (here under a file; a read-only /dev/shm alike) is refused too.
        let e = RootLease::take_at(&file.join("root")).expect_err("no root under a file").to_string();
        assert!(e.contains("cannot create it"), "{e}");
        assert!(RootLease::take_at(&tmp.path().join("fresh")).unwrap().held());
    }

    #[test]
    fn a_lease_is_never_on_a_root_that_is_being_removed() {
        // Processes creating their first files under a root while others remove it when unused:
        // under a lease the root, once there, stays until the lease goes, so no creation fails.
        let tmp = tempfile::tempdir().unwrap();
        let root = tmp.path().join("root");
        let stop = std::sync::atomic::AtomicBool::new(false);
        let removed = std::thread::scope(|s| {
            let remover = s.spawn(|| {
                let mut n = 0;
                while !stop.load(std::sync::atomic::Ordering::Relaxed) {
                    n += remove_unused_root_at(&root);
                    // Runs end far apart; a remover that never lets go would starve the leases.
                    std::thread::sleep(Duration::from_micros(50));
                }
                n
            });
            let makers: Vec<_> = (0..3u64)
                .map(|t| {
                    let root = &root;
                    s.spawn(move || {
                        for i in 0..300 {
                            let lease = RootLease::take_at(root).unwrap();
                            assert!(lease.held());
                            let node = root.join("nodes").join(format!("{t}-{i}"));
                            std::fs::create_dir_all(&node).unwrap();
                            std::fs::write(node.join("node"), b"alive").unwrap();
                            std::fs::remove_dir_all(&node).unwrap();
                            drop(lease);
                            // Moments when no process holds a lease, for the remover to use.
                            std::thread::sleep(Duration::from_micros(100 * (t + 1)));
                        }
                    })
                })
                .collect();
            let made: Vec<_> = makers.into_iter().map(|m| m.join()).collect();
            stop.store(true, std::sync::atomic::Ordering::Relaxed);
            for m in made {
                m.unwrap();
            }
            remover.join().unwrap()
        });
        assert!(removed > 30, "the remover found the root unused {removed} times");
        remove_unused_root_at(&root);
        assert!(!root.exists());
    }
}
