//! Round trip coordinator → agent → coordinator over iziman's transport, against iceoryx2's own
//! publish-subscribe plus event ping-pong with a `u64`, both between two processes, measured in
//! one run (BENCHMARKS.md). The child process is this same executable, started with
//! `IZIMAN_IPC_ECHO` set.
//!
//! The `iziman` cases sleep on the wake-up between sends, as an agent does with
//! `launch.spin_us = 0`; the `polled` cases poll the inbox, yielding the core between looks, as
//! the coordinator does by default; the `crowded` cases add two processes that only yield on
//! the echo's core, as the agents with nothing to do in a stage poll beside the one asked. The
//! `iceoryx2_polled`, `_quiet` and `_spun` cases are iceoryx2 alone with both sides polling:
//! yielding between looks and waking the other side after each send (as iziman does), yielding
//! without the wake-ups, and spinning without either (across cores only).

use std::hint::black_box;
use std::process::{Child, Command};
use std::time::{Duration, Instant};

use criterion::{Criterion, criterion_group};
use iceoryx2::prelude::*;
use iziman::protocol::{Msg, SearchRequest};
use iziman::runtime::cores::pin;
use iziman::runtime::host::AgentPorts;
use iziman::runtime::transport::{COORDINATOR, KEY_FD, KEY_FD_ENV, RootLease, RunKey, Transport, root};

/// iceoryx2's defaults but for the prefix and the root: iziman's, so that the run's clean-up
/// (`transport::cleanup_prefix`) finds the files and the root goes when the last user leaves.
fn raw_config(prefix: &str) -> Config {
    let mut c = Config::default();
    c.global.prefix = iceoryx2_bb_system_types::file_name::FileName::new(prefix.as_bytes()).unwrap();
    c.global.set_root_path(&iceoryx2_bb_system_types::path::Path::new(root().as_bytes()).unwrap());
    c
}

type PubSub = iceoryx2::service::port_factory::publish_subscribe::PortFactory<ipc::Service, u64, ()>;
type Event = iceoryx2::service::port_factory::event::PortFactory<ipc::Service>;

/// The raw iceoryx2 baseline's services: ping and pong, each with its event (and the lease on
/// the root, dropped last).
fn raw_services(prefix: &str) -> (Node<ipc::Service>, PubSub, PubSub, Event, Event, RootLease) {
    let lease = RootLease::take().unwrap();
    let node = NodeBuilder::new().config(&raw_config(prefix)).create::<ipc::Service>().unwrap();
    let ps =
        |n: &str| node.service_builder(&n.try_into().unwrap()).publish_subscribe::<u64>().open_or_create().unwrap();
    let ev = |n: &str| node.service_builder(&n.try_into().unwrap()).event().open_or_create().unwrap();
    let (ping, pong, ping_ev, pong_ev) = (ps("ping"), ps("pong"), ev("ping_ev"), ev("pong_ev"));
    (node, ping, pong, ping_ev, pong_ev, lease)
}

/// What a polling side of the raw cases does between two looks at an empty inbox.
fn between_looks(mode: &str) {
    if mode == "spun" {
        std::hint::spin_loop();
    } else {
        std::thread::yield_now();
    }
}

/// The bench's side of a raw iceoryx2 case: the services, its ports and the echo started on
/// `cpu` as `kind`.
struct Raw {
    prefix: String,
    publ: iceoryx2::port::publisher::Publisher<ipc::Service, u64, ()>,
    sub: iceoryx2::port::subscriber::Subscriber<ipc::Service, u64, ()>,
    notifier: iceoryx2::port::notifier::Notifier<ipc::Service>,
    listener: iceoryx2::port::listener::Listener<ipc::Service>,
    child: Child,
    _services: (Node<ipc::Service>, PubSub, PubSub, Event, Event, RootLease),
}

impl Raw {
    fn start(kind: &str, cpu: usize) -> Self {
        let prefix = iziman::runtime::transport::new_prefix();
        let services = raw_services(&prefix);
        let (_, ping, pong, ping_ev, pong_ev, _) = &services;
        let publ = ping.publisher_builder().create().unwrap();
        let sub = pong.subscriber_builder().create().unwrap();
        let notifier = ping_ev.notifier_builder().create().unwrap();
        let listener = pong_ev.listener_builder().create().unwrap();
        let child = spawn_echo(kind, &prefix, cpu);
        // Until the echo holds its ports: a sample sent before its subscriber exists is lost.
        use iceoryx2::service::port_factory::PortFactory;
        let until = Instant::now() + Duration::from_secs(10);
        while ping.dynamic_config().number_of_subscribers() == 0 || ping_ev.dynamic_config().number_of_listeners() == 0
        {
            assert!(Instant::now() < until, "echo did not start");
            std::thread::sleep(Duration::from_millis(1));
        }
        Self { prefix, publ, sub, notifier, listener, child, _services: services }
    }

    /// Sends `v`, waking the echo if `wake`.
    fn send(&self, v: u64, wake: bool) {
        self.publ.loan_uninit().unwrap().write_payload(v).send().unwrap();
        if wake {
            self.notifier.notify().unwrap();
        }
    }

    /// Tells the echo to stop, waits for it and removes the services' files.
    fn finish(self) {
        self.send(u64::MAX, true);
        let Self { prefix, publ, sub, notifier, listener, child, _services } = self;
        finish(child);
        drop((publ, sub, notifier, listener, _services));
        iziman::runtime::transport::cleanup_prefix(&prefix);
    }
}

/// The echo side: iziman agent ports answering every message with itself, or raw iceoryx2.
fn echo(kind: &str, prefix: &str) {
    if kind == "iziman" {
        let mut ports = AgentPorts::open(prefix, 0).unwrap();
        while let Ok(Some(batch)) = ports.next_batch() {
            for m in batch {
                ports.reply(&m).unwrap();
            }
        }
    } else {
        let (_node, ping, pong, ping_ev, pong_ev, _lease) = raw_services(prefix);
        let sub = ping.subscriber_builder().create().unwrap();
        let publ = pong.publisher_builder().create().unwrap();
        let listener = ping_ev.listener_builder().create().unwrap();
        let notifier = pong_ev.notifier_builder().create().unwrap();
        if let Some(mode) = kind.strip_prefix("raw_") {
            // Polling, without sleeping: yielding between looks (`polled`, `quiet`) or spinning
            // (`spun`); `polled` wakes the bench's side after each reply as iziman's agents do.
            loop {
                let Some(s) = sub.receive().unwrap() else {
                    between_looks(mode);
                    continue;
                };
                let v = *s;
                if v == u64::MAX {
                    return;
                }
                publ.loan_uninit().unwrap().write_payload(v).send().unwrap();
                if mode == "polled" {
                    notifier.notify().unwrap();
                }
            }
        }
        loop {
            let _ = listener.timed_wait(|_| {}, Duration::from_secs(5));
            let _ = listener.try_wait(|_| {});
            while let Some(s) = sub.receive().unwrap() {
                let v = *s;
                if v == u64::MAX {
                    return;
                }
                publ.loan_uninit().unwrap().write_payload(v).send().unwrap();
                notifier.notify().unwrap();
            }
        }
    }
}

/// A process that only yields its core, as an agent polling an empty inbox does, until killed.
fn yielder() {
    loop {
        std::thread::yield_now();
    }
}

/// Starts this executable as an echo (or a yielder) on `cpu`, with the run's key on its key
/// descriptor as `iziman run` hands it.
fn spawn_echo(kind: &str, prefix: &str, cpu: usize) -> Child {
    use std::io::Write;
    use std::os::fd::{AsRawFd, FromRawFd, OwnedFd};
    use std::os::unix::process::CommandExt;
    let mut fds = [0i32; 2];
    // SAFETY: pipe2 writes two new descriptors into the array.
    assert_eq!(unsafe { libc::pipe2(fds.as_mut_ptr(), libc::O_CLOEXEC) }, 0);
    // SAFETY: both descriptors were just made and are owned by nothing else.
    let (read, mut write) = unsafe { (OwnedFd::from_raw_fd(fds[0]), std::fs::File::from_raw_fd(fds[1])) };
    write.write_all(&key().bytes()).unwrap();
    drop(write);
    let fd = read.as_raw_fd();
    let mut cmd = Command::new(std::env::current_exe().unwrap());
    cmd.env("IZIMAN_IPC_ECHO", format!("{kind}:{prefix}:{cpu}")).env(KEY_FD_ENV, KEY_FD.to_string());
    let parent = std::process::id();
    // SAFETY: only async-signal-safe calls. The child dies with this process (a panicking bench
    // leaves no echo or yielder behind); dup2 leaves the copy open across exec, but not when the
    // pipe already is that descriptor: hence the F_SETFD.
    unsafe {
        cmd.pre_exec(move || {
            iziman::runtime::signals::die_with_parent(parent);
            if libc::dup2(fd, KEY_FD) < 0 || libc::fcntl(KEY_FD, libc::F_SETFD, 0) < 0 {
                return Err(std::io::Error::last_os_error());
            }
            Ok(())
        });
    }
    cmd.spawn().unwrap()
}

/// Waits for a child told to stop; one still there after 10 s is killed (the bench then fails
/// rather than hangs).
fn finish(mut child: Child) {
    let until = Instant::now() + Duration::from_secs(10);
    while child.try_wait().unwrap().is_none() {
        if Instant::now() > until {
            let _ = child.kill();
            let _ = child.wait();
            panic!("the echo did not stop");
        }
        std::thread::sleep(Duration::from_millis(5));
    }
}

/// The bench's run key, installed in this process on first use.
fn key() -> RunKey {
    static KEY: std::sync::OnceLock<RunKey> = std::sync::OnceLock::new();
    *KEY.get_or_init(|| {
        let k = RunKey::fresh().unwrap();
        iziman::runtime::transport::install_key(k);
        k
    })
}

fn ipc(c: &mut Criterion) {
    let cores = std::thread::available_parallelism().map(|n| n.get()).unwrap_or(1);
    let mut g = c.benchmark_group("round_trip");
    g.measurement_time(Duration::from_secs(4));
    for (placement, other) in [("same_core", 0usize), ("other_core", 1usize.min(cores - 1))] {
        pin(0, 0);
        // iziman: a SearchRequest to slot 0, its echo back.
        let prefix = iziman::runtime::transport::new_prefix();
        key();
        let mut t = Transport::new(&prefix, COORDINATOR, "bench").unwrap();
        let services = t.create_services(&[0, COORDINATOR]).unwrap();
        // The bench's ports before the echo starts: a hello sent before the inlet exists is lost.
        let to = t.outlet(0).unwrap();
        let from = t.inlet(0).unwrap();
        let wake = t.wakeup().unwrap();
        let child = spawn_echo("iziman", &prefix, other);
        // Wait for the echo's hello.
        let until = Instant::now() + Duration::from_secs(10);
        while from.receive().unwrap().is_none() {
            assert!(Instant::now() < until, "echo did not start");
            let _ = wake.wait(Duration::from_millis(10));
        }
        let req = Msg::Search(SearchRequest {
            frame: 1,
            attempt: 0,
            round: 0,
            joint: 0,
            reserved: [0; 3],
            context: [[0.5; 2]; 6],
        });
        // Between a send and its echo the bench's side sleeps on its wake-up, or polls.
        let mut round_trip = |name: &str, t: &mut Transport, poll: bool| {
            g.bench_function(format!("{name}/{placement}"), |b| {
                b.iter(|| {
                    let seq = t.next_seq();
                    to.send(COORDINATOR, seq, black_box(&req)).unwrap();
                    loop {
                        if let Some(w) = from.receive().unwrap() {
                            break black_box(w);
                        }
                        if poll {
                            std::thread::yield_now();
                        } else {
                            wake.wait(Duration::from_secs(1)).unwrap();
                        }
                    }
                })
            });
        };
        round_trip("iziman", &mut t, false);
        round_trip("polled", &mut t, true);
        let mut crowd: Vec<Child> = (0..2).map(|_| spawn_echo("yield", "-", other)).collect();
        std::thread::sleep(Duration::from_millis(100));
        round_trip("polled_crowded", &mut t, true);
        for c in &mut crowd {
            let _ = c.kill();
            let _ = c.wait();
        }
        let stop = Msg::Control(iziman::protocol::Control::new(iziman::protocol::ControlKind::Stop, 0, 0));
        to.send(COORDINATOR, t.next_seq(), &stop).unwrap();
        finish(child);
        drop((to, from, wake, services, t));
        iziman::runtime::transport::cleanup_prefix(&prefix);

        // iceoryx2 alone: a u64 over publish-subscribe, woken by an event, and back.
        let raw = Raw::start("raw", other);
        let mut k = 0u64;
        g.bench_function(format!("iceoryx2/{placement}"), |b| {
            b.iter(|| {
                k += 1;
                raw.send(k, true);
                loop {
                    if let Some(s) = raw.sub.receive().unwrap() {
                        break black_box(*s);
                    }
                    let _ = raw.listener.timed_wait(|_| {}, Duration::from_secs(1));
                    let _ = raw.listener.try_wait(|_| {});
                }
            })
        });
        raw.finish();

        // iceoryx2 alone, both sides polling: the floor under iziman's `polled` cases. Spinning
        // needs a core of its own for each side, so only across cores.
        let modes: &[&str] =
            if placement == "other_core" { &["polled", "quiet", "spun"] } else { &["polled", "quiet"] };
        for &mode in modes {
            let raw = Raw::start(&format!("raw_{mode}"), other);
            g.bench_function(format!("iceoryx2_{mode}/{placement}"), |b| {
                b.iter(|| {
                    k += 1;
                    raw.send(k, mode == "polled");
                    loop {
                        if let Some(s) = raw.sub.receive().unwrap() {
                            break black_box(*s);
                        }
                        between_looks(mode);
                    }
                })
            });
            raw.finish();
        }
    }
    g.finish();
}

criterion_group!(benches, ipc);

fn main() {
    if let Ok(spec) = std::env::var("IZIMAN_IPC_ECHO") {
        let mut parts = spec.splitn(3, ':');
        let (kind, prefix, cpu) = (parts.next().unwrap(), parts.next().unwrap(), parts.next().unwrap());
        pin(0, cpu.parse().unwrap());
        if kind == "yield" {
            yielder();
        }
        echo(kind, prefix);
        return;
    }
    benches();
    Criterion::default().configure_from_args().final_summary();
}
