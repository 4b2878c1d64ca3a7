//! Criterion benches of the engine (results and commands in BENCHMARKS.md):
//! - `posture_evaluation`: one candidate completed, checked and scored;
//! - `joint_swarm_iteration`: one PSO iteration of one joint swarm on the gait objective;
//! - `pso_core/*`: the PSO core alone, 30-D, 30 particles, 30,000 evaluations, against a plain
//!   global-best loop written without the core (the reference the issue names);
//! - `planned_search_fitness`, `planned_evaluation`: the same under the planned rule of the default
//!   walk (`config/walk.toml`): a swarm's score of one particle, the stability agent's judgement;
//! - `default_walk`: whole walks in one process (frames per second = frames / time): the paper's,
//!   and the default walk on one thread and on the automatic placement (two threads on two cores);
//! - `startup`: what every agent process does before its hello (configuration, model), and the
//!   handed plan's decoding that replaces the model's build in a multi-process run.

use std::hint::black_box;
use std::path::Path;

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use iziman::config;
use iziman::model::coords::{Coords, coords};
use iziman::model::objective::{LegMemo, Model, Task, evaluate, search_fitness_memo};
use iziman::search::pso::{PsoParams, PsoVariant, Swarm, Topology, functions, minimise, stream};
use rand::RngExt;

fn load(name: &str) -> config::RunConfig {
    config::load(&Path::new(env!("CARGO_MANIFEST_DIR")).join(format!("config/{name}.toml"))).expect(name)
}

/// The paper's walk (`config/paper.toml`, static rule), the PSO benches' objective since the start.
fn default_config() -> config::RunConfig {
    load("paper")
}

/// A mid-swing frame of a walk, as the swarms see it.
fn mid_swing(cfg: &config::RunConfig) -> (Model, Task, Coords) {
    let cfg = cfg.clone();
    let walk = iziman::runtime::local::run_in_process(&cfg).expect("walk");
    let model = cfg.model();
    let i = walk.frames.iter().position(|f| f.step == 3 && f.phase == iziman::model::gait::Phase::Single).unwrap() + 5;
    let prev = &walk.frames[i - 1];
    let f = &walk.frames[i];
    let support = match f.support {
        iziman::model::walk::Support::One(s) => s,
        _ => unreachable!("a single-support frame"),
    };
    let swing = support.other();
    let body = &f.eval.body;
    let task = Task {
        frame: f.frame,
        step: f.step,
        phase: f.phase,
        goal: iziman::model::gait::Goal::Swing,
        root: support,
        root_ankle: body.legs[support.index()].ankle,
        other_ankle: body.legs[swing.index()].ankle - nalgebra::Vector3::new(0.04, 0.0, 0.0),
        target: body.legs[support.index()].ankle
            + nalgebra::Vector3::new(0.04, 2.0 * body.legs[swing.index()].ankle.y, 0.0),
        memory: prev.eval.pose,
        velocity_scale: [[0.01; 2]; 6],
        com_history: [prev.eval.com; 2],
        memory_prev: prev.eval.pose,
    };
    let c = coords(&model.walker, &prev.eval.pose);
    (model, task, c)
}

fn posture(c: &mut Criterion) {
    let (model, task, context) = mid_swing(&default_config());
    c.bench_function("posture_evaluation", |b| {
        b.iter(|| evaluate(black_box(&model), black_box(&task), black_box(&context)))
    });
    // The default walk's (planned rule): what a swarm scores per particle (its leg memo warm, as
    // in a search: one joint moves), and what the stability agent judges (projection, ZMP).
    let (pm, pt, pc) = mid_swing(&load("walk"));
    let hip = iziman::model::joint::JointId::new(pt.root.other(), iziman::model::joint::Joint::Hip);
    let mut memo = LegMemo::default();
    let mut k = 0u64;
    c.bench_function("planned_search_fitness", |b| {
        b.iter(|| {
            k += 1;
            let mut cc = pc;
            cc[hip.index()][0] += 1e-9 * (k % 64) as f64;
            search_fitness_memo(black_box(&pm), black_box(&pt), black_box(&cc), &mut memo)
        })
    });
    c.bench_function("planned_evaluation", |b| b.iter(|| evaluate(black_box(&pm), black_box(&pt), black_box(&pc))));
    let joint = iziman::model::joint::JointId::new(task.root.other(), iziman::model::joint::Joint::Hip);
    let mut rng = stream(1, 1);
    let mut swarm = Swarm::<2>::new(20, PsoParams::default());
    let mut f = |x: &[f64; 2]| {
        let mut cc = context;
        cc[joint.index()] = *x;
        evaluate(&model, &task, &cc).fitness
    };
    let m = context[joint.index()];
    let r = 2.4f64.to_radians();
    swarm.reset(&mut rng, [m[0] - r, m[1] - r], [m[0] + r, m[1] + r], Some(m), [0.25 * r; 2], &mut f);
    let mut g = c.benchmark_group("joint_swarm_iteration");
    g.throughput(Throughput::Elements(20));
    g.bench_function("20_particles", |b| b.iter(|| swarm.iterate(&mut rng, &mut f)));
    g.finish();
}

/// The reference: a plain global-best constriction PSO over `Vec<f64>`s, no bounds bookkeeping
/// beyond a clamp, the same generator.
fn plain_loop(f: fn(&[f64; 30]) -> f64, lo: f64, hi: f64, n: usize, iterations: usize, seed: u64) -> f64 {
    let mut rng = stream(seed, 0);
    let (chi, c1, c2) = (0.7298, 1.49618, 1.49618);
    let mut x = vec![[0.0; 30]; n];
    let mut v = vec![[0.0; 30]; n];
    for p in x.iter_mut() {
        for d in p.iter_mut() {
            *d = lo + rng.random::<f64>() * (hi - lo);
        }
    }
    let mut p = x.clone();
    let mut pf: Vec<f64> = x.iter().map(f).collect();
    let mut g = (0..n).min_by(|&a, &b| pf[a].total_cmp(&pf[b])).unwrap();
    for _ in 0..iterations {
        for i in 0..n {
            let gb = p[g];
            for d in 0..30 {
                let r1: f64 = rng.random();
                let r2: f64 = rng.random();
                v[i][d] = chi * (v[i][d] + c1 * r1 * (p[i][d] - x[i][d]) + c2 * r2 * (gb[d] - x[i][d]));
                x[i][d] = (x[i][d] + v[i][d]).clamp(lo, hi);
            }
            let fx = f(&x[i]);
            if fx < pf[i] {
                pf[i] = fx;
                p[i] = x[i];
                if fx < pf[g] {
                    g = i;
                }
            }
        }
    }
    pf[g]
}

fn pso_core(c: &mut Criterion) {
    type Objective = fn(&[f64; 30]) -> f64;
    let cases: [(&str, Objective, f64, f64); 3] = [
        ("sphere", functions::sphere::<30>, -5.12, 5.12),
        ("rosenbrock", functions::rosenbrock::<30>, -5.0, 10.0),
        ("rastrigin", functions::rastrigin::<30>, -5.12, 5.12),
    ];
    let mut g = c.benchmark_group("pso_core");
    g.sample_size(20);
    // 30 particles × 1000 iterations = 30,000 particle updates and evaluations per run.
    g.throughput(Throughput::Elements(30_000));
    let params = PsoParams { variant: PsoVariant::Constriction, topology: Topology::Global, ..PsoParams::default() };
    for (name, f, lo, hi) in cases {
        g.bench_function(format!("{name}/iziman"), |b| b.iter(|| minimise::<30, _>(params, 30, 999, lo, hi, 1, f).1));
        g.bench_function(format!("{name}/plain_loop"), |b| b.iter(|| plain_loop(f, lo, hi, 30, 999, 1)));
    }
    g.finish();
}

fn walk(c: &mut Criterion) {
    let mut g = c.benchmark_group("default_walk");
    g.sample_size(10);
    for (name, pin) in [("paper", "auto"), ("walk", "one-core"), ("walk", "auto")] {
        let mut cfg = load(name);
        cfg.launch.pin = if pin == "auto" { config::Pinning::Auto } else { config::Pinning::OneCore };
        let frames = iziman::runtime::local::run_in_process(&cfg).unwrap().frames.len() as u64;
        g.throughput(Throughput::Elements(frames));
        g.bench_function(format!("in_process/{name}/{pin}"), |b| {
            b.iter(|| iziman::runtime::local::run_in_process(black_box(&cfg)).unwrap())
        });
    }
    g.finish();
}

/// What every agent process does before it says hello: the configuration read and validated
/// (the planned walk's postures checked against the limits), then its model (the plan) built.
fn startup(c: &mut Criterion) {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("config/walk.toml");
    let mut g = c.benchmark_group("startup");
    // The process's model is built once and kept (`config::run::model_of`): after the first
    // load, reading the file again costs the parse and the checks only.
    g.bench_function("load_config_again", |b| b.iter(|| config::load(black_box(&path)).unwrap()));
    let cfg = config::load(&path).unwrap();
    g.bench_function("model_build", |b| {
        b.iter(|| Model::new(black_box(cfg.walker.clone()), cfg.gait, cfg.stability.rule()))
    });
    // What an agent does instead when the launcher hands it the plan: decode it.
    let bytes = config::handover(&cfg).expect("a planned walk");
    g.bench_function("plan_handover_decode", |b| b.iter(|| config::receive_handover(black_box(&bytes)).unwrap()));
    g.finish();
}

criterion_group!(benches, posture, pso_core, walk, startup);
criterion_main!(benches);
