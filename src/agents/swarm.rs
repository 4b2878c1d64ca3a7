//! A joint swarm (GAIT.md "the multi-swarm search"): the joint's memory particle plus a swarm of
//! search particles that explore the box the joint can reach in one frame. It answers the
//! coordinator only: a [`SearchRequest`] with a [`SearchReply`].
//!
//! Between frames a swarm keeps nothing the coordinator does not also have: each frame attempt
//! draws from its own stream (seed, joint, frame, attempt) and starts from the memory particle and
//! the velocity scale in the [`crate::protocol::FrameTask`]. A swarm restarted in the middle of a
//! walk therefore searches exactly as the one it replaces would have.

use std::sync::Arc;

use crate::agents::{Agent, AgentError};
use crate::config::SwarmParams;
use crate::model::coords::{Coords, coords, coords_of};
use crate::model::gait::Phase;
use crate::model::joint::{Joint, JointId};
use crate::model::objective::{LegMemo, Model, Task, search_fitness_memo};
use crate::protocol::{Msg, SearchReply, SearchRequest};
use crate::search::pso::{Batch, Objective, Rng, Swarm, stream};
use crate::search::team::{Evaluations, Partner, evaluate};

/// The swarm of one joint.
#[derive(Debug, Clone)]
pub struct JointSwarm {
    id: JointId,
    model: Arc<Model>,
    params: SwarmParams,
    pso: Swarm<2>,
    rng: Rng,
    seed: u64,
    /// The memory particle, in this swarm's search coordinates.
    memory: [f64; 2],
    task: Option<(Task, u32)>,
    active: bool,
    last_context: Option<Coords>,
    scored: Scored,
    /// A second thread to share each batch of scoring with when this swarm searches alone in
    /// its stage (double support: the other leg's swarms are idle); `None` keeps it serial.
    team: Option<Arc<dyn Partner>>,
}

/// A batch shares its scoring with the team from this many candidates not remembered.
const TEAM_BATCH: usize = 4;

/// One batch of candidates of a swarm, in the context of its request: what a [`Partner`] shares.
struct Candidates {
    model: Arc<Model>,
    task: Task,
    id: JointId,
    context: Coords,
    xs: Vec<[f64; 2]>,
}

impl Evaluations for Candidates {
    type Scratch = LegMemo;
    fn len(&self) -> usize {
        self.xs.len()
    }
    fn value(&self, i: usize, memo: &mut LegMemo) -> f64 {
        candidate_fitness(&self.model, &self.task, self.id, &self.context, &self.xs[i], memo)
    }
}

/// The threads a request of `task` may share its scoring with: only a swarm alone in its stage
/// (in single support both legs' chains already search at once, one per core; sharing there
/// too was measured slower at the default size: the batches cost more than the idle ends
/// of the stages give back).
fn team_for<'a>(team: &'a Option<Arc<dyn Partner>>, task: &Task) -> Option<&'a dyn Partner> {
    if task.phase == Phase::Single { None } else { team.as_deref() }
}

/// The fitness of joint `id` at `x` in `context`: the task's search fitness of the context with
/// this joint's coordinates replaced.
fn candidate_fitness(
    model: &Model,
    task: &Task,
    id: JointId,
    context: &Coords,
    x: &[f64; 2],
    memo: &mut LegMemo,
) -> f64 {
    let mut c = *context;
    c[id.index()] = *x;
    search_fitness_memo(model, task, &c, memo)
}

/// The fitness values this swarm has computed for its current task and context, by the
/// candidate's exact bits: a particle that lands where one already was (held in a corner of its
/// box, or at rest) is not scored again. The fitness is a pure function of the task, the context
/// and the candidate, so a remembered value is the one a new evaluation would give, to the bit.
/// Direct-mapped: a slot per hash of the bits, the newest value in it; a new context or task
/// starts a new generation, which empties every slot at once.
#[derive(Debug, Clone)]
struct Scored {
    /// The context's bits the values hold for.
    context: Option<[[u64; 2]; 6]>,
    generation: u32,
    slots: Box<[([u64; 2], f64, u32); SCORED_SLOTS]>,
}

/// Slots of [`Scored`]: a power of two, several times a request's evaluations at the default size.
const SCORED_SLOTS: usize = 256;

impl Default for Scored {
    fn default() -> Self {
        Self { context: None, generation: 1, slots: Box::new([([0; 2], 0.0, 0); SCORED_SLOTS]) }
    }
}

impl Scored {
    /// Forgets every value unless they were computed in this context.
    fn keep_for(&mut self, context: &Coords) {
        let bits = context.map(|c| c.map(f64::to_bits));
        if self.context != Some(bits) {
            self.generation = self.generation.wrapping_add(1).max(1);
            self.context = Some(bits);
        }
    }

    fn forget(&mut self) {
        self.context = None;
    }

    fn slot(x: &[f64; 2]) -> ([u64; 2], usize) {
        let key = x.map(f64::to_bits);
        let h = (key[0].rotate_left(29) ^ key[1]).wrapping_mul(0x9E37_79B9_7F4A_7C15);
        (key, (h >> 56) as usize % SCORED_SLOTS)
    }

    /// The remembered value of `x`, if any.
    fn get(&self, x: &[f64; 2]) -> Option<f64> {
        let (key, i) = Self::slot(x);
        let slot = &self.slots[i];
        (slot.2 == self.generation && slot.0 == key).then_some(slot.1)
    }

    /// Remembers `v` as the value of `x`.
    fn put(&mut self, x: &[f64; 2], v: f64) {
        let (key, i) = Self::slot(x);
        self.slots[i] = (key, v, self.generation);
    }

    /// The value of `x`, computed by `f` unless it is remembered.
    #[cfg(test)]
    fn value(&mut self, x: &[f64; 2], f: impl FnOnce() -> f64) -> f64 {
        if let Some(v) = self.get(x) {
            return v;
        }
        let v = f();
        self.put(x, v);
        v
    }
}

impl JointSwarm {
    /// The swarm of joint `id` for a run seeded with `seed`.
    pub fn new(id: JointId, model: Model, params: SwarmParams, seed: u64) -> Self {
        Self {
            id,
            pso: Swarm::new(params.particles, params.pso),
            rng: stream(seed, 0),
            seed,
            model: Arc::new(model),
            params,
            memory: [0.0; 2],
            task: None,
            active: false,
            last_context: None,
            scored: Scored::default(),
            team: None,
        }
    }

    /// This swarm sharing its scoring with `team` when it searches alone in its stage.
    pub fn with_team(mut self, team: Option<Arc<dyn Partner>>) -> Self {
        self.team = team;
        self
    }

    /// The stream of one frame attempt of joint `id`: distinct for every (joint, frame, attempt).
    pub fn stream_id(id: JointId, frame: u32, attempt: u32) -> u64 {
        ((1 + id.index() as u64) << 56) | ((frame as u64) << 20) | (attempt as u64 & 0xF_FFFF)
    }

    /// The swarm's objective for one request: each batch's candidates not remembered are
    /// scored (with the team when one is given), then remembered.
    fn objective<'a>(
        model: &'a Arc<Model>,
        task: &'a Task,
        id: JointId,
        context: Coords,
        scored: &'a mut Scored,
        team: Option<&'a dyn Partner>,
    ) -> impl Objective<2> + 'a {
        let mut memo = LegMemo::default();
        let mut misses = Vec::new();
        scored.keep_for(&context);
        Batch(move |xs: &[[f64; 2]], out: &mut [f64]| {
            misses.clear();
            for (i, x) in xs.iter().enumerate() {
                match scored.get(x) {
                    Some(v) => out[i] = v,
                    None => misses.push(i),
                }
            }
            match team {
                Some(team) if misses.len() >= TEAM_BATCH => {
                    let xs_missed = misses.iter().map(|&i| xs[i]).collect();
                    let work = Candidates { model: model.clone(), task: *task, id, context, xs: xs_missed };
                    for (&i, v) in misses.iter().zip(evaluate(Some(team), work, &mut memo)) {
                        out[i] = v;
                    }
                }
                _ => {
                    for &i in &misses {
                        out[i] = candidate_fitness(model, task, id, &context, &xs[i], &mut memo);
                    }
                }
            }
            for &i in &misses {
                scored.put(&xs[i], out[i]);
            }
        })
    }

    /// Starts the search of a frame: the box is the joint's reach in one frame around the memory
    /// particle, cut to the joint limits; particle 0 is the memory particle itself.
    fn begin(&mut self, task: Task, attempt: u32) {
        self.memory = coords_of(&self.model.walker, &task.memory, self.id);
        self.active = task.active_joints().contains(&self.id);
        self.task = Some((task, attempt));
        self.last_context = None;
        self.scored.forget();
        self.rng = stream(self.seed, Self::stream_id(self.id, task.frame, attempt));
        if !self.active {
            return;
        }
        // Leg-axis pitch has no limits of its own (the stability agent checks the joint angles it
        // gives); rolls and the knee are boxed by their joint limits.
        let mut lim = self.model.walker.limits.of(self.id.joint);
        if self.id.joint != Joint::Knee {
            lim[0] = [-std::f64::consts::FRAC_PI_2, std::f64::consts::FRAC_PI_2];
        }
        let r = self.params.search_step_rad;
        let mut lo = [0.0; 2];
        let mut hi = [0.0; 2];
        for d in 0..2 {
            lo[d] = (self.memory[d] - r).max(lim[d][0]);
            hi[d] = (self.memory[d] + r).min(lim[d][1]);
            if lo[d] > hi[d] {
                // The memory sits outside its limits (it never does once committed); search the
                // nearest edge.
                let edge = self.memory[d].clamp(lim[d][0], lim[d][1]);
                lo[d] = edge;
                hi[d] = edge;
            }
        }
        let context = coords(&self.model.walker, &task.memory);
        let scale = task.velocity_scale[self.id.index()];
        let team = team_for(&self.team, &task);
        let mut f = Self::objective(&self.model, &task, self.id, context, &mut self.scored, team);
        self.pso.reset(&mut self.rng, lo, hi, Some(self.memory), scale, &mut f);
        drop(f);
        if let Some(t) = team {
            t.rest();
        }
        self.last_context = Some(context);
    }

    fn search(&mut self, req: &SearchRequest) -> Result<SearchReply, AgentError> {
        let unexpected = |what: String| AgentError::Unexpected { agent: format!("swarm-{}", self.id.name()), what };
        let Some((task, attempt)) = self.task else {
            return Err(unexpected("a search before any frame task".into()));
        };
        if req.frame != task.frame || req.attempt != attempt {
            return Err(unexpected(format!(
                "a search for frame {} attempt {} during frame {} attempt {attempt}",
                req.frame, req.attempt, task.frame
            )));
        }
        if req.joint as usize != self.id.index() {
            return Err(unexpected(format!("a search for joint {}", req.joint)));
        }
        if !self.active {
            return Err(unexpected(format!(
                "a search in frame {}: its joint is derived by closure in this phase",
                req.frame
            )));
        }
        if !req.context.iter().flatten().all(|v| v.is_finite()) {
            return Err(unexpected("a context with a non-finite value".into()));
        }
        let before = self.pso.evaluations();
        let team = team_for(&self.team, &task);
        let mut f = Self::objective(&self.model, &task, self.id, req.context, &mut self.scored, team);
        if self.last_context != Some(req.context) {
            self.pso.reevaluate(&mut f);
        }
        let per_round = self.params.iterations_per_round();
        // A frame searched again after a veto runs every iteration: the early end that the first
        // search can afford missed the posture the stability agent could commit (with a wide box,
        // a fast joint limit's, it did so until the walk failed; docs/ALGORITHM.md item 18).
        let stall = if attempt == 0 { self.params.stall_iterations } else { 0 };
        let iterations = self.pso.iterate_until_stall(&mut self.rng, &mut f, per_round, stall);
        drop(f);
        if let Some(t) = team {
            t.rest();
        }
        self.last_context = Some(req.context);
        let (best, fitness) = self.pso.best();
        Ok(SearchReply {
            frame: req.frame,
            attempt: req.attempt,
            round: req.round,
            joint: self.id.index() as u8,
            reserved: [0; 3],
            best,
            fitness,
            evaluations: self.pso.evaluations() - before,
            iterations: iterations as u32,
            reserved2: 0,
            velocity_rms: self.pso.velocity_rms(),
        })
    }
}

impl Agent for JointSwarm {
    fn handle(&mut self, msg: &Msg) -> Result<Option<Msg>, AgentError> {
        match msg {
            Msg::Task(t) => {
                let task = Task::try_from(t)?;
                self.begin(task, t.attempt);
                Ok(None)
            }
            Msg::Search(req) => Ok(Some(Msg::Reply(self.search(req)?))),
            other => {
                Err(AgentError::Unexpected { agent: format!("swarm-{}", self.id.name()), what: format!("{other:?}") })
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    proptest! {
        /// A remembered fitness is returned only for the same candidate bits in the same context
        /// and task; everything else is computed, whatever shares its slot.
        #[test]
        fn a_fitness_is_remembered_only_for_the_same_candidate_and_context(
            xs in proptest::collection::vec((-1.0f64..1.0, -1.0f64..1.0), 1..600),
            c in -1.0f64..1.0,
        ) {
            let f = |x: &[f64; 2]| x[0] * 3.0 + x[1].sin();
            let mut s = Scored::default();
            let context = [[c, 0.0]; 6];
            s.keep_for(&context);
            for &(a, b) in &xs {
                let x = [a, b];
                let v = s.value(&x, || f(&x));
                prop_assert_eq!(v.to_bits(), f(&x).to_bits());
                // Asked again at once, it is remembered.
                let mut called = false;
                let w = s.value(&x, || { called = true; f(&x) });
                prop_assert!(!called && w.to_bits() == v.to_bits());
            }
            // Whatever shares a slot, every value is the function's.
            for &(a, b) in xs.iter().rev() {
                let x = [a, b];
                prop_assert_eq!(s.value(&x, || f(&x)).to_bits(), f(&x).to_bits());
            }
            // Another context, and a new task, compute everything again.
            let x = [xs[0].0, xs[0].1];
            s.keep_for(&[[c, -0.0]; 6]);
            let mut again = false;
            s.value(&x, || { again = true; f(&x) });
            prop_assert!(again, "a context differing in the sign of a zero is another context");
            s.forget();
            s.keep_for(&[[c, -0.0]; 6]);
            let mut again = false;
            s.value(&x, || { again = true; f(&x) });
            prop_assert!(again, "a new task forgets");
        }
    }
}
