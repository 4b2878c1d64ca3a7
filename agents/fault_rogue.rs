//! Fault injection: a rogue process outside the run. It knows the run's prefix (every agent has it
//! on its command line) but not the run's key. For as long as it is told, it tries to publish on
//! every `in` and `out` service of the run — forged tasks, verdicts, journal records and control
//! messages of every kind, claiming every sender, sealed with a key of its own and unsealed — and
//! wakes every slot. It prints what it managed as one JSON line. Used by
//! `tests/it/runtime.rs::a_rogue_process_that_knows_the_prefix_changes_nothing`.

use std::process::ExitCode;
use std::time::{Duration, Instant};

use clap::Parser;
use iziman::protocol::{Control, ControlKind, FrameTask, Msg, Record};
use iziman::runtime::fault::forged_acceptance;
use iziman::runtime::transport::{self, COORDINATOR, LAUNCHER, Pub, RunKey, STABILITY, Transport, Wire};

#[derive(Parser)]
struct Args {
    /// The run's prefix.
    #[arg(long)]
    prefix: String,
    /// The agent slots of the run (0 to 7 and the controllers').
    #[arg(long, default_value = "0,1,2,3,4,5,6,7")]
    slots: String,
    /// How long to keep trying, ms.
    #[arg(long, default_value_t = 2000)]
    for_ms: u64,
}

fn forgeries() -> Vec<Msg> {
    use zerocopy::FromZeros;
    let mut out = vec![
        Msg::Task(FrameTask::new_zeroed()),
        Msg::Verdict(forged_acceptance(0, 0)),
        Msg::Record(Record::new_zeroed()),
    ];
    for kind in [
        ControlKind::Start,
        ControlKind::Stop,
        ControlKind::Hello,
        ControlKind::Restart,
        ControlKind::Restarted,
        ControlKind::Done,
        ControlKind::Journal,
        ControlKind::Disabled,
    ] {
        out.push(Msg::Control(Control::new(kind, STABILITY as u8, 0)));
    }
    out
}

fn main() -> ExitCode {
    let args = Args::parse();
    let slots: Vec<usize> = args.slots.split(',').filter_map(|s| s.trim().parse().ok()).collect();
    // A key of its own: the run's is not to be had.
    let Ok(key) = RunKey::fresh() else { return ExitCode::FAILURE };
    transport::install_key(key);
    let Ok(t) = Transport::new(&args.prefix, LAUNCHER, "rogue") else {
        println!("{{\"opened\": false}}");
        return ExitCode::SUCCESS;
    };
    let (mut refused, mut sent, mut wakeups) = (0u64, 0u64, 0u64);
    let mut publishers: Vec<Pub> = Vec::new();
    let mut notifiers = Vec::new();
    let until = Instant::now() + Duration::from_millis(args.for_ms);
    let mut seq = 1u64 << 62;
    while Instant::now() < until {
        if publishers.is_empty() {
            for &slot in &slots {
                for dir in ["in", "out"] {
                    match t.publisher(dir, slot) {
                        Ok(p) => publishers.push(p),
                        Err(_) => refused += 1,
                    }
                }
            }
        }
        if notifiers.is_empty() {
            notifiers = slots.iter().chain([&LAUNCHER]).filter_map(|&s| t.notifier(s).ok()).collect();
        }
        for p in &publishers {
            for m in forgeries() {
                for from in [COORDINATOR, LAUNCHER, STABILITY, 0] {
                    seq += 1;
                    let w = Wire::new(from, seq, &m);
                    let ok = p.send_raw(p.seal(w), &[]).is_ok() as u64 + p.send_raw(w, &[]).is_ok() as u64;
                    sent += ok;
                }
            }
        }
        for n in &notifiers {
            wakeups += n.notify().is_ok() as u64;
        }
        std::thread::sleep(Duration::from_millis(5));
    }
    println!(
        "{{\"opened\": true, \"publishers_refused\": {refused}, \"publishers\": {}, \"sent\": {sent}, \"wakeups\": {wakeups}}}",
        publishers.len()
    );
    ExitCode::SUCCESS
}
