//! Round trip coordinator → agent → coordinator over iziman's transport, against iceoryx2's own
//! publish-subscribe plus event ping-pong with a `u64`, both between two processes, measured in
//! one run (BENCHMARKS.md). The child process is this same executable, started with
//! `IZIMAN_IPC_ECHO` set.

use std::hint::black_box;
use std::process::{Child, Command};
use std::time::{Duration, Instant};

use criterion::{Criterion, criterion_group};
use iceoryx2::prelude::*;
use iziman::protocol::{Msg, SearchRequest};
use iziman::runtime::host::AgentPorts;
use iziman::runtime::transport::{COORDINATOR, Transport};

fn pin(cpu: usize) {
    // SAFETY: a zeroed cpu_set_t with one bit set is a valid argument.
    unsafe {
        let mut set: libc::cpu_set_t = std::mem::zeroed();
        libc::CPU_SET(cpu, &mut set);
        libc::sched_setaffinity(0, std::mem::size_of::<libc::cpu_set_t>(), &set);
    }
}

fn raw_config(prefix: &str) -> Config {
    let mut c = Config::default();
    c.global.prefix = iceoryx2_bb_system_types::file_name::FileName::new(prefix.as_bytes()).unwrap();
    c
}

type PubSub = iceoryx2::service::port_factory::publish_subscribe::PortFactory<ipc::Service, u64, ()>;
type Event = iceoryx2::service::port_factory::event::PortFactory<ipc::Service>;

/// The raw iceoryx2 baseline's services: ping and pong, each with its event.
fn raw_services(prefix: &str) -> (Node<ipc::Service>, PubSub, PubSub, Event, Event) {
    let node = NodeBuilder::new().config(&raw_config(prefix)).create::<ipc::Service>().unwrap();
    let ps =
        |n: &str| node.service_builder(&n.try_into().unwrap()).publish_subscribe::<u64>().open_or_create().unwrap();
    let ev = |n: &str| node.service_builder(&n.try_into().unwrap()).event().open_or_create().unwrap();
    let (ping, pong, ping_ev, pong_ev) = (ps("ping"), ps("pong"), ev("ping_ev"), ev("pong_ev"));
    (node, ping, pong, ping_ev, pong_ev)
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
        let (_node, ping, pong, ping_ev, pong_ev) = raw_services(prefix);
        let sub = ping.subscriber_builder().create().unwrap();
        let publ = pong.publisher_builder().create().unwrap();
        let listener = ping_ev.listener_builder().create().unwrap();
        let notifier = pong_ev.notifier_builder().create().unwrap();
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

fn spawn_echo(kind: &str, prefix: &str, cpu: usize) -> Child {
    Command::new(std::env::current_exe().unwrap())
        .env("IZIMAN_IPC_ECHO", format!("{kind}:{prefix}:{cpu}"))
        .spawn()
        .unwrap()
}

fn ipc(c: &mut Criterion) {
    let cores = std::thread::available_parallelism().map(|n| n.get()).unwrap_or(1);
    let mut g = c.benchmark_group("round_trip");
    g.measurement_time(Duration::from_secs(4));
    for (placement, other) in [("same_core", 0usize), ("other_core", 1usize.min(cores - 1))] {
        pin(0);
        // iziman: a SearchRequest to slot 0, its echo back.
        let prefix = iziman::runtime::transport::new_prefix();
        let mut child = spawn_echo("iziman", &prefix, other);
        let mut t = Transport::new(&prefix, COORDINATOR, "bench").unwrap();
        let to = t.outlet(0).unwrap();
        let from = t.inlet(0).unwrap();
        let wake = t.wakeup().unwrap();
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
        g.bench_function(format!("iziman/{placement}"), |b| {
            b.iter(|| {
                let seq = t.next_seq();
                to.send(COORDINATOR, seq, black_box(&req)).unwrap();
                loop {
                    if let Some(w) = from.receive().unwrap() {
                        break black_box(w);
                    }
                    wake.wait(Duration::from_secs(1)).unwrap();
                }
            })
        });
        to.send(
            COORDINATOR,
            0,
            &Msg::Control(iziman::protocol::Control::new(iziman::protocol::ControlKind::Stop, 0, 0)),
        )
        .unwrap();
        let _ = child.wait();
        drop((to, from, wake, t));
        iziman::runtime::transport::cleanup_prefix(&prefix);

        // iceoryx2 alone: a u64 over publish-subscribe, woken by an event, and back.
        let prefix = iziman::runtime::transport::new_prefix();
        let (node, ping, pong, ping_ev, pong_ev) = raw_services(&prefix);
        let publ = ping.publisher_builder().create().unwrap();
        let sub = pong.subscriber_builder().create().unwrap();
        let notifier = ping_ev.notifier_builder().create().unwrap();
        let listener = pong_ev.listener_builder().create().unwrap();
        let mut child = spawn_echo("raw", &prefix, other);
        std::thread::sleep(Duration::from_millis(300));
        let mut k = 0u64;
        g.bench_function(format!("iceoryx2/{placement}"), |b| {
            b.iter(|| {
                k += 1;
                publ.loan_uninit().unwrap().write_payload(k).send().unwrap();
                notifier.notify().unwrap();
                loop {
                    if let Some(s) = sub.receive().unwrap() {
                        break black_box(*s);
                    }
                    let _ = listener.timed_wait(|_| {}, Duration::from_secs(1));
                    let _ = listener.try_wait(|_| {});
                }
            })
        });
        publ.loan_uninit().unwrap().write_payload(u64::MAX).send().unwrap();
        notifier.notify().unwrap();
        let _ = child.wait();
        drop((publ, sub, notifier, listener, ping, pong, ping_ev, pong_ev, node));
        iziman::runtime::transport::cleanup_prefix(&prefix);
    }
    g.finish();
}

criterion_group!(benches, ipc);

fn main() {
    if let Ok(spec) = std::env::var("IZIMAN_IPC_ECHO") {
        let mut parts = spec.splitn(3, ':');
        let (kind, prefix, cpu) = (parts.next().unwrap(), parts.next().unwrap(), parts.next().unwrap());
        pin(cpu.parse().unwrap());
        echo(kind, prefix);
        return;
    }
    benches();
    Criterion::default().configure_from_args().final_summary();
}
