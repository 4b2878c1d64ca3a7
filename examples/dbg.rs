use iziman::agents::coordinator::Coordinator;
use iziman::gait::Model;
use iziman::runtime::LocalBus;
fn main() {
    let path = std::env::args().nth(1).unwrap();
    let mut cfg = iziman::config::load(std::path::Path::new(&path)).unwrap();
    if let Some(s) = std::env::args().nth(2) {
        cfg.seed = s.parse().unwrap();
    }
    cfg.gait.max_phase_frames = 60;
    let mut bus = LocalBus::new(&cfg);
    let mut c = Coordinator::new(Model::new(&cfg), cfg.swarm);
    let r = c.run(&mut bus);
    let frames = match &r {
        Ok(w) => w.frames.clone(),
        Err(_) => c.frames().to_vec(),
    };
    {
        for f in &frames {
            let e = &f.eval;
            let b = &e.body;
            println!(
                "{} {:?} st{} pel {:.4} {:.4} {:.4} L {:.4} {:.4} {:.4} R {:.4} {:.4} {:.4} com {:.4} {:.4} m {:.4} rm {:.4} fit {:.4} task {:.4} v {:?}",
                f.frame,
                f.phase,
                f.step,
                b.pelvis.x,
                b.pelvis.y,
                b.pelvis.z,
                b.legs[0].ankle.x,
                b.legs[0].ankle.y,
                b.legs[0].ankle.z,
                b.legs[1].ankle.x,
                b.legs[1].ankle.y,
                b.legs[1].ankle.z,
                e.com.x,
                e.com.y,
                e.margin,
                e.root_margin,
                e.fitness,
                e.task,
                e.violation.map(|v| v.reason)
            );
            if std::env::var("ANG").is_ok() {
                println!(
                    "   {:?}",
                    e.pose
                        .flat10()
                        .map(|a| (a.to_degrees() * 10.0).round() / 10.0)
                );
            }
        }
    }
    match r {
        Ok(w) => {
            for s in &w.steps {
                println!("{:?}", s);
            }
            println!("{:?}", w.stats);
        }
        Err(e) => println!("ERR {e}"),
    }
}
#[allow(dead_code)]
fn unused() {}
