//! The PSO core: eqs. 6 and 7 with the inertia (Shi and Eberhart) or constriction (Clerc and
//! Kennedy) form of the velocity update, personal and neighbourhood bests, and bounds that keep
//! every particle inside its box. Generic over the dimension `D` with fixed-size arrays, so an
//! iteration allocates nothing; the objective is any `FnMut(&[f64; D]) -> f64` to minimise.
//!
//! Randomness comes from the caller's generator, so each swarm owns one stream split off the run
//! seed ([`stream`]) and one seed gives one result.

use rand::RngExt;
use rand_xoshiro::Xoshiro256PlusPlus;
use rand_xoshiro::rand_core::SeedableRng;
use serde::{Deserialize, Serialize};

/// The generator every swarm uses: small, fast, and with a documented, version-stable output.
pub type Rng = Xoshiro256PlusPlus;

/// The independent stream number `stream` of run seed `seed` (SplitMix64 mixing of both, then
/// Xoshiro256++ seeding): swarms, retries and tests each take their own stream.
pub fn stream(seed: u64, stream: u64) -> Rng {
    let mut z = seed ^ stream.wrapping_mul(0x9E37_79B9_7F4A_7C15).rotate_left(17);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    Rng::seed_from_u64(z ^ (z >> 31))
}

/// The coefficients of eq. 6.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PsoParams {
    /// Update form.
    pub variant: PsoVariant,
    /// Inertia weight `w` (inertia form).
    pub inertia: f64,
    /// Constriction factor `χ` (constriction form).
    pub chi: f64,
    /// Personal coefficient `c1`.
    pub c1: f64,
    /// Social coefficient `c2`.
    pub c2: f64,
    /// Neighbourhood of `p_lbest`.
    pub topology: Topology,
}

impl Default for PsoParams {
    /// Clerc's constriction with χ = 0.7298 and c1 = c2 = 1.49618, global best.
    fn default() -> Self {
        Self {
            variant: PsoVariant::Constriction,
            inertia: 0.7298,
            chi: 0.7298,
            c1: 1.49618,
            c2: 1.49618,
            topology: Topology::Global,
        }
    }
}

/// Which form of the velocity update (eq. 6) the swarms use.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(rename_all = "lowercase")]
pub enum PsoVariant {
    /// `v ← w·v + c1·r1·(p − x) + c2·r2·(g − x)` (Shi and Eberhart).
    Inertia,
    /// `v ← χ·(v + c1·r1·(p − x) + c2·r2·(g − x))` (Clerc and Kennedy).
    Constriction,
}

/// Which particles a particle's neighbourhood best (`p_lbest` of eq. 6) is taken over.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(rename_all = "lowercase")]
pub enum Topology {
    /// Every particle sees the whole swarm.
    Global,
    /// Each particle sees itself and its two ring neighbours.
    Ring,
}

/// What a swarm minimises: the fitness of each of a batch of candidates (one iteration's
/// positions, or the personal bests to score again), written in order into `out`. Any
/// `FnMut(&[f64; D]) -> f64` is one, scoring the candidates one after the other; [`Batch`]
/// wraps a function that scores a whole batch (on several threads, say).
pub trait Objective<const D: usize> {
    /// `out[i]` = the fitness of `xs[i]` (the slices have the same length).
    fn score(&mut self, xs: &[[f64; D]], out: &mut [f64]);
}

impl<const D: usize, F: FnMut(&[f64; D]) -> f64> Objective<D> for F {
    fn score(&mut self, xs: &[[f64; D]], out: &mut [f64]) {
        for (x, o) in xs.iter().zip(out) {
            *o = self(x);
        }
    }
}

/// An [`Objective`] from a function that scores a whole batch.
pub struct Batch<G>(pub G);

impl<const D: usize, G: FnMut(&[[f64; D]], &mut [f64])> Objective<D> for Batch<G> {
    fn score(&mut self, xs: &[[f64; D]], out: &mut [f64]) {
        (self.0)(xs, out)
    }
}

/// A swarm of particles in a box of `D` dimensions.
#[derive(Debug, Clone)]
pub struct Swarm<const D: usize> {
    params: PsoParams,
    /// Positions `x_i`.
    x: Vec<[f64; D]>,
    /// Velocities `v_i`.
    v: Vec<[f64; D]>,
    /// Personal bests and their fitness.
    p: Vec<[f64; D]>,
    pf: Vec<f64>,
    /// The fitness of each position this iteration (scratch).
    fx: Vec<f64>,
    /// Neighbourhood best index of each particle (scratch, refreshed every iteration).
    nb: Vec<usize>,
    /// Index of the swarm's best personal best.
    best: usize,
    lo: [f64; D],
    hi: [f64; D],
    vmax: [f64; D],
    evaluations: u64,
}

impl<const D: usize> Swarm<D> {
    /// A swarm of `n` particles (at least one), all at the origin of a zero box until
    /// [`Swarm::reset`].
    pub fn new(n: usize, params: PsoParams) -> Self {
        let n = n.max(1);
        Self {
            params,
            x: vec![[0.0; D]; n],
            v: vec![[0.0; D]; n],
            p: vec![[0.0; D]; n],
            pf: vec![f64::INFINITY; n],
            fx: vec![f64::INFINITY; n],
            nb: vec![0; n],
            best: 0,
            lo: [0.0; D],
            hi: [0.0; D],
            vmax: [0.0; D],
            evaluations: 0,
        }
    }

    /// Number of particles.
    pub fn len(&self) -> usize {
        self.x.len()
    }

    /// Never true: a swarm has at least one particle.
    pub fn is_empty(&self) -> bool {
        false
    }

    /// Places the particles uniformly in `[lo, hi]` (particle 0 at `anchor` when given: the
    /// memory particle, so the search never ends worse than where it started), gives each a
    /// velocity drawn uniformly in `±velocity_scale` per dimension (clamped to the box size), and
    /// evaluates them.
    pub fn reset<F: Objective<D>>(
        &mut self,
        rng: &mut Rng,
        lo: [f64; D],
        hi: [f64; D],
        anchor: Option<[f64; D]>,
        velocity_scale: [f64; D],
        f: &mut F,
    ) {
        self.lo = lo;
        self.hi = hi;
        for d in 0..D {
            self.vmax[d] = (hi[d] - lo[d]).max(0.0);
        }
        for i in 0..self.x.len() {
            let mut xi = [0.0; D];
            let mut vi = [0.0; D];
            for d in 0..D {
                xi[d] = lo[d] + rng.random::<f64>() * (hi[d] - lo[d]);
                let s = velocity_scale[d].abs().min(self.vmax[d]);
                vi[d] = (2.0 * rng.random::<f64>() - 1.0) * s;
            }
            if let (0, Some(a)) = (i, anchor) {
                for d in 0..D {
                    xi[d] = a[d].clamp(lo[d], hi[d]);
                }
            }
            self.x[i] = xi;
            self.v[i] = vi;
            self.p[i] = xi;
        }
        f.score(&self.p, &mut self.pf);
        self.evaluations += self.x.len() as u64;
        self.refresh_best();
    }

    /// Evaluates every personal best again: the objective changed (a cooperative swarm's
    /// context moved), so yesterday's fitness values are stale.
    pub fn reevaluate<F: Objective<D>>(&mut self, f: &mut F) {
        f.score(&self.p, &mut self.pf);
        self.evaluations += self.p.len() as u64;
        self.refresh_best();
    }

    fn refresh_best(&mut self) {
        let mut b = 0;
        for i in 1..self.pf.len() {
            if self.pf[i] < self.pf[b] {
                b = i;
            }
        }
        self.best = b;
    }

    fn refresh_neighbourhoods(&mut self) {
        let n = self.x.len();
        match self.params.topology {
            Topology::Global => self.nb.iter_mut().for_each(|b| *b = self.best),
            Topology::Ring => {
                for i in 0..n {
                    let (l, r) = ((i + n - 1) % n, (i + 1) % n);
                    let mut b = i;
                    if self.pf[l] < self.pf[b] {
                        b = l;
                    }
                    if self.pf[r] < self.pf[b] {
                        b = r;
                    }
                    self.nb[i] = b;
                }
            }
        }
    }

    /// One iteration: eq. 6 for every velocity and eq. 7 for every position (clamped into the
    /// box, the clamped velocity component zeroed), each particle scored and its personal best
    /// updated in particle order, so a particle after its neighbourhood best moves toward that
    /// best as already updated in this iteration. The particles are scored in batches as large as
    /// that order allows: a batch is scored when the next particle's neighbourhood best is in it
    /// (under the global topology, the swarm's best particle ends the first batch; under the
    /// ring, a batch ends wherever a particle's best is the one before it). The values and the
    /// result are those of scoring each particle the moment it moves, to the bit.
    pub fn iterate<F: Objective<D>>(&mut self, rng: &mut Rng, f: &mut F) {
        self.refresh_neighbourhoods();
        let PsoParams { variant, inertia, chi, c1, c2, .. } = self.params;
        // Both forms of eq. 6 are `v ← a·v + b·(c1·r1·(p − x) + c2·r2·(g − x))`.
        let (a, b) = match variant {
            PsoVariant::Inertia => (inertia, 1.0),
            PsoVariant::Constriction => (chi, chi),
        };
        let (bc1, bc2) = (b * c1, b * c2);
        let (lo, hi) = (self.lo, self.hi);
        // Particles `pending..i` have moved and are not scored yet.
        let mut pending = 0;
        for i in 0..self.x.len() {
            let g = self.nb[i];
            if (pending..i).contains(&g) {
                self.score(pending, i, f);
                pending = i;
            }
            let (x, v, p, g) = (&mut self.x[i], &mut self.v[i], &self.p[i], &self.p[g]);
            for d in 0..D {
                let r1: f64 = rng.random();
                let r2: f64 = rng.random();
                let vd = a * v[d] + bc1 * r1 * (p[d] - x[d]) + bc2 * r2 * (g[d] - x[d]);
                let xd = x[d] + vd;
                let xc = xd.clamp(lo[d], hi[d]);
                // Absorbing walls: a particle that hits the box stops there, which also bounds
                // every velocity by the box size (`vmax`) without a second clamp.
                v[d] = if xc == xd { vd } else { 0.0 };
                x[d] = xc;
            }
        }
        self.score(pending, self.x.len(), f);
        self.evaluations += self.x.len() as u64;
        self.refresh_best();
    }

    /// Scores the moved particles `from..to` as one batch and updates their personal bests.
    fn score<F: Objective<D>>(&mut self, from: usize, to: usize, f: &mut F) {
        if from == to {
            return;
        }
        f.score(&self.x[from..to], &mut self.fx[from..to]);
        for i in from..to {
            if self.fx[i] < self.pf[i] {
                self.pf[i] = self.fx[i];
                self.p[i] = self.x[i];
            }
        }
    }

    /// Up to `iterations` iterations, ending early after `stall` iterations in a row that found
    /// no better best (`stall` 0: all of them); returns how many ran. The iterations that run
    /// are those [`Swarm::iterate`] gives, so a run that does not stall is theirs to the bit.
    pub fn iterate_until_stall<F: Objective<D>>(
        &mut self,
        rng: &mut Rng,
        f: &mut F,
        iterations: usize,
        stall: usize,
    ) -> usize {
        let mut without = 0;
        for ran in 1..=iterations {
            let before = self.best().1;
            self.iterate(rng, f);
            without = if self.best().1 < before { 0 } else { without + 1 };
            if stall > 0 && without >= stall {
                return ran;
            }
        }
        iterations
    }

    /// The swarm's best position and its fitness.
    pub fn best(&self) -> ([f64; D], f64) {
        (self.p[self.best], self.pf[self.best])
    }

    /// Root-mean-square velocity per dimension: the "particle dynamics" a swarm hands to its
    /// mirror at a change of support.
    pub fn velocity_rms(&self) -> [f64; D] {
        let mut out = [0.0; D];
        for v in &self.v {
            for d in 0..D {
                out[d] += v[d] * v[d];
            }
        }
        out.map(|s| (s / self.v.len() as f64).sqrt())
    }

    /// Objective evaluations made so far.
    pub fn evaluations(&self) -> u64 {
        self.evaluations
    }
}

/// Standard test functions for the PSO core (minimum 0 at the origin, except Rosenbrock's at
/// `(1, …, 1)`).
pub mod functions {
    /// Sphere: `Σ x²`.
    pub fn sphere<const D: usize>(x: &[f64; D]) -> f64 {
        x.iter().map(|v| v * v).sum()
    }

    /// Rosenbrock: `Σ 100 (x_{i+1} − x_i²)² + (1 − x_i)²`.
    pub fn rosenbrock<const D: usize>(x: &[f64; D]) -> f64 {
        x.windows(2).map(|w| 100.0 * (w[1] - w[0] * w[0]).powi(2) + (1.0 - w[0]).powi(2)).sum()
    }

    /// Rastrigin: `10 D + Σ x² − 10 cos(2π x)`.
    pub fn rastrigin<const D: usize>(x: &[f64; D]) -> f64 {
        10.0 * D as f64 + x.iter().map(|v| v * v - 10.0 * (std::f64::consts::TAU * v).cos()).sum::<f64>()
    }
}

/// Minimises `f` over `[lo, hi]^D` with `n` particles for `iterations` iterations; returns the
/// best position and fitness. The PSO core alone, for tests and benchmarks.
pub fn minimise<const D: usize, F: Objective<D>>(
    params: PsoParams,
    n: usize,
    iterations: usize,
    lo: f64,
    hi: f64,
    seed: u64,
    mut f: F,
) -> ([f64; D], f64) {
    let mut rng = stream(seed, 0);
    let mut s = Swarm::<D>::new(n, params);
    s.reset(&mut rng, [lo; D], [hi; D], None, [0.1 * (hi - lo); D], &mut f);
    for _ in 0..iterations {
        s.iterate(&mut rng, &mut f);
    }
    s.best()
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    #[test]
    fn converges_on_sphere_and_rosenbrock() {
        let (_, f) = minimise::<10, _>(PsoParams::default(), 30, 500, -5.12, 5.12, 7, functions::sphere);
        assert!(f < 1e-10, "sphere {f}");
        let (x, f) = minimise::<2, _>(PsoParams::default(), 30, 1000, -2.0, 2.0, 7, functions::rosenbrock);
        assert!(f < 1e-8 && (x[0] - 1.0).abs() < 1e-3, "rosenbrock {f} at {x:?}");
        let ring = PsoParams { topology: Topology::Ring, ..PsoParams::default() };
        let (_, f) = minimise::<10, _>(ring, 30, 800, -5.12, 5.12, 7, functions::sphere);
        assert!(f < 1e-6, "ring sphere {f}");
        let inertia = PsoParams { variant: PsoVariant::Inertia, ..PsoParams::default() };
        let (_, f) = minimise::<10, _>(inertia, 30, 800, -5.12, 5.12, 7, functions::sphere);
        assert!(f < 1e-6, "inertia sphere {f}");
    }

    #[test]
    fn same_seed_same_result_other_seed_other_result() {
        let a = minimise::<5, _>(PsoParams::default(), 10, 20, -5.0, 5.0, 1, functions::rastrigin);
        let b = minimise::<5, _>(PsoParams::default(), 10, 20, -5.0, 5.0, 1, functions::rastrigin);
        let c = minimise::<5, _>(PsoParams::default(), 10, 20, -5.0, 5.0, 2, functions::rastrigin);
        assert_eq!(a, b);
        assert_ne!(a, c);
    }

    #[test]
    fn an_optimum_outside_the_box_is_found_on_its_edge() {
        let mut rng = stream(5, 3);
        let mut s = Swarm::<2>::new(10, PsoParams::default());
        let mut f = |x: &[f64; 2]| (x[0] - 50.0).powi(2) + (x[1] + 50.0).powi(2);
        s.reset(&mut rng, [-1.0; 2], [1.0; 2], None, [0.5; 2], &mut f);
        for _ in 0..100 {
            s.iterate(&mut rng, &mut f);
        }
        let (b, _) = s.best();
        assert!((b[0] - 1.0).abs() < 1e-6 && (b[1] + 1.0).abs() < 1e-6, "{b:?}");
    }

    /// Eqs. 6 and 7 with each particle scored the moment it moves: what [`Swarm::iterate`]
    /// must give, whatever batches it scores in.
    #[allow(clippy::needless_range_loop)] // the indices as eqs. 6 and 7 write them
    fn iterate_one_by_one<const D: usize>(
        s: &mut Swarm<D>,
        rng: &mut super::Rng,
        f: &mut impl FnMut(&[f64; D]) -> f64,
    ) {
        s.refresh_neighbourhoods();
        let PsoParams { variant, inertia, chi, c1, c2, .. } = s.params;
        let (a, b) = match variant {
            PsoVariant::Inertia => (inertia, 1.0),
            PsoVariant::Constriction => (chi, chi),
        };
        for i in 0..s.x.len() {
            let g = s.p[s.nb[i]];
            for d in 0..D {
                let r1: f64 = rng.random();
                let r2: f64 = rng.random();
                let vd = a * s.v[i][d] + b * c1 * r1 * (s.p[i][d] - s.x[i][d]) + b * c2 * r2 * (g[d] - s.x[i][d]);
                let xd = s.x[i][d] + vd;
                let xc = xd.clamp(s.lo[d], s.hi[d]);
                s.v[i][d] = if xc == xd { vd } else { 0.0 };
                s.x[i][d] = xc;
            }
            let fx = f(&s.x[i]);
            if fx < s.pf[i] {
                s.pf[i] = fx;
                s.p[i] = s.x[i];
            }
        }
        s.evaluations += s.x.len() as u64;
        s.refresh_best();
    }

    proptest! {
        /// A run that stalls stops exactly `stall` iterations after its best last improved, and
        /// is, up to there, the plain iterations to the bit; without a stall bound every
        /// iteration runs.
        #[test]
        fn a_swarm_stops_after_its_stall_and_only_then(
            seed in any::<u64>(), n in 1usize..12, iterations in 1usize..30, stall in 0usize..4,
        ) {
            let mut f = |x: &[f64; 2]| functions::rastrigin(x);
            let mut s = Swarm::<2>::new(n, PsoParams::default());
            let mut rng = stream(seed, 5);
            s.reset(&mut rng, [-5.0; 2], [5.0; 2], None, [1.0; 2], &mut f);
            let (mut plain, mut plain_rng) = (s.clone(), rng.clone());
            let ran = s.iterate_until_stall(&mut rng, &mut f, iterations, stall);
            prop_assert!((1..=iterations).contains(&ran));
            // The plain iterations, with the bests they reach.
            let mut bests = vec![plain.best().1];
            for _ in 0..ran {
                plain.iterate(&mut plain_rng, &mut f);
                bests.push(plain.best().1);
            }
            prop_assert_eq!(plain.best().0.map(f64::to_bits), s.best().0.map(f64::to_bits));
            prop_assert_eq!(plain.evaluations(), s.evaluations());
            let improved = |k: usize| bests[k] < bests[k - 1];
            if stall == 0 || ran < stall {
                prop_assert_eq!(ran, iterations);
            } else if ran < iterations {
                // The last `stall` iterations found nothing better, and the one before did (or
                // was the start).
                prop_assert!((ran + 1 - stall..=ran).all(|k| !improved(k)));
                prop_assert!(ran == stall || improved(ran - stall));
            } else {
                // Every window of `stall` iterations before the last found something better.
                prop_assert!((stall..ran).all(|end| (end + 1 - stall..=end).any(improved)));
            }
        }

        #[test]
        fn particles_never_leave_the_box(seed in any::<u64>(), lo in -3.0f64..0.0, w in 0.0f64..2.0, n in 1usize..12) {
            let hi = lo + w;
            let mut rng = stream(seed, 3);
            let mut s = Swarm::<2>::new(n, PsoParams::default());
            let mut seen_outside = false;
            // The objective pulls toward a point far outside the box.
            let mut f = |x: &[f64; 2]| {
                if x.iter().any(|v| *v < lo || *v > hi) { seen_outside = true; }
                (x[0] - 50.0).powi(2) + (x[1] + 50.0).powi(2)
            };
            s.reset(&mut rng, [lo; 2], [hi; 2], Some([lo; 2]), [1.0; 2], &mut f);
            for _ in 0..30 { s.iterate(&mut rng, &mut f); }
            prop_assert!(!seen_outside);
            let (b, _) = s.best();
            prop_assert!(b.iter().all(|v| *v >= lo && *v <= hi));
        }

        /// Scoring in batches changes nothing: the same positions, bests and values, to the bit,
        /// as scoring each particle the moment it moves, in every variant and topology; and under
        /// the global topology an iteration needs at most two batches.
        #[test]
        fn batches_score_as_one_particle_at_a_time(
            seed in any::<u64>(), n in 1usize..40, ring in any::<bool>(), inertia in any::<bool>(),
        ) {
            let params = PsoParams {
                topology: if ring { Topology::Ring } else { Topology::Global },
                variant: if inertia { PsoVariant::Inertia } else { PsoVariant::Constriction },
                ..PsoParams::default()
            };
            let mut f = |x: &[f64; 3]| functions::rastrigin(x);
            let (mut rng_a, mut rng_b) = (stream(seed, 1), stream(seed, 1));
            let mut a = Swarm::<3>::new(n, params);
            a.reset(&mut rng_a, [-5.0; 3], [5.0; 3], Some([1.0, 2.0, 3.0]), [1.0; 3], &mut f);
            let mut b = a.clone();
            rng_b.clone_from(&rng_a);
            for _ in 0..15 {
                let mut batches = 0;
                let mut batched = Batch(|xs: &[[f64; 3]], out: &mut [f64]| {
                    batches += 1;
                    for (x, o) in xs.iter().zip(out) {
                        *o = functions::rastrigin(x);
                    }
                });
                a.iterate(&mut rng_a, &mut batched);
                iterate_one_by_one(&mut b, &mut rng_b, &mut f);
                let bits = |s: &Swarm<3>| {
                    let points = s.x.iter().chain(&s.v).chain(&s.p).flatten().map(|v| v.to_bits());
                    (points.collect::<Vec<_>>(), s.pf.iter().map(|v| v.to_bits()).collect::<Vec<_>>(), s.best)
                };
                prop_assert_eq!(bits(&a), bits(&b));
                if !ring {
                    prop_assert!(batches <= 2, "{} batches", batches);
                }
            }
        }

        #[test]
        fn the_best_never_gets_worse(seed in any::<u64>()) {
            let mut rng = stream(seed, 0);
            let mut s = Swarm::<3>::new(8, PsoParams::default());
            let mut f = |x: &[f64; 3]| functions::rastrigin(x);
            s.reset(&mut rng, [-5.0; 3], [5.0; 3], Some([1.0, 2.0, 3.0]), [1.0; 3], &mut f);
            let start = functions::rastrigin(&[1.0, 2.0, 3.0]);
            let mut last = s.best().1;
            prop_assert!(last <= start);
            for _ in 0..20 {
                s.iterate(&mut rng, &mut f);
                let b = s.best().1;
                prop_assert!(b <= last);
                last = b;
            }
        }
    }
}
