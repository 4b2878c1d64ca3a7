//! Arbitration between the controllers that command one joint (docs/ALGORITHM.md,
//! "Arbitration"). Pure functions: the coordinator gathers the candidates, this module settles
//! them, the stability agent judges the postures that result.
//!
//! For each searched joint the candidates are the joint swarm's best and the command of every
//! controller that claims the joint. In rank order (1 is the highest), a candidate joins the first
//! group whose leader it agrees with (every coordinate within the tolerance); a group's value is
//! the mean of its members, its rank its leader's. The groups, best rank first, are the joint's
//! choices. Posture `k` takes every joint's `k`-th choice (its last when it has fewer), so a
//! vetoed first choice gives way to the next candidate; a last posture keeps every contested
//! joint at its memory particle.

use crate::model::coords::Coords;
use crate::model::joint::JointId;

/// Who proposed a value.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Source {
    /// The joint's PSO swarm.
    Swarm,
    /// The `[[controller]]` entry of this index.
    Controller(u8),
}

/// One proposed value for one joint.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Candidate {
    /// Who proposed it.
    pub source: Source,
    /// Its rank (1 is the highest).
    pub rank: u32,
    /// The value, in the joint's search coordinates, rad.
    pub value: [f64; 2],
}

/// Candidates that agree, merged.
#[derive(Debug, Clone, PartialEq)]
pub struct Group {
    /// Indices into the decision's candidates, leader first.
    pub members: Vec<usize>,
    /// Mean of the members' values.
    pub value: [f64; 2],
    /// The leader's rank.
    pub rank: u32,
}

/// How a joint's candidates were settled.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Settled {
    /// One candidate only.
    Uncontested,
    /// Every candidate agreed; they were merged.
    Merged,
    /// Candidates disagreed in size but not in direction; the higher rank won.
    Rank,
    /// Candidates moved the joint in opposite directions from its memory particle (one flexes
    /// what the other extends); the higher rank won.
    Antagonist,
}

impl Settled {
    /// Snake-case name, as traced.
    pub fn name(self) -> &'static str {
        match self {
            Settled::Uncontested => "uncontested",
            Settled::Merged => "merged",
            Settled::Rank => "rank",
            Settled::Antagonist => "antagonist",
        }
    }
}

/// The settlement of one joint.
#[derive(Debug, Clone, PartialEq)]
pub struct Decision {
    /// The joint.
    pub joint: JointId,
    /// Its memory particle.
    pub memory: [f64; 2],
    /// Every candidate, in rank order.
    pub candidates: Vec<Candidate>,
    /// The choices, best first.
    pub groups: Vec<Group>,
    /// How the first choice was reached.
    pub settled: Settled,
}

fn agree(a: &[f64; 2], b: &[f64; 2], tol: f64) -> bool {
    (a[0] - b[0]).abs() <= tol && (a[1] - b[1]).abs() <= tol
}

/// Settles one joint's candidates (see the module doc). `candidates` may come in any order;
/// ranks are distinct (the configuration makes sure of it).
pub fn decide(joint: JointId, memory: [f64; 2], mut candidates: Vec<Candidate>, tol: f64) -> Decision {
    candidates.sort_by_key(|c| c.rank);
    let mut groups: Vec<Group> = Vec::new();
    for (i, c) in candidates.iter().enumerate() {
        match groups.iter_mut().find(|g| agree(&candidates[g.members[0]].value, &c.value, tol)) {
            Some(g) => g.members.push(i),
            None => groups.push(Group { members: vec![i], value: c.value, rank: c.rank }),
        }
    }
    for g in &mut groups {
        let n = g.members.len() as f64;
        g.value = [0, 1].map(|d| g.members.iter().map(|&i| candidates[i].value[d]).sum::<f64>() / n);
    }
    let settled = match groups.len() {
        _ if candidates.len() <= 1 => Settled::Uncontested,
        1 => Settled::Merged,
        _ => {
            let (a, b) = (groups[0].value, groups[1].value);
            let opposed = (0..2).any(|d| {
                let (da, db) = (a[d] - memory[d], b[d] - memory[d]);
                da * db < 0.0 && da.abs() > tol && db.abs() > tol
            });
            if opposed { Settled::Antagonist } else { Settled::Rank }
        }
    };
    Decision { joint, memory, candidates, groups, settled }
}

/// What one joint takes in one posture.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Choice {
    /// The group of this index.
    Group(usize),
    /// Its memory particle (no candidate passed).
    Memory,
}

/// The postures to try, in order, with each joint's choice in each. `base` gives the joints no
/// decision covers (the swarms' candidate). Identical consecutive postures are tried once.
pub fn postures(base: &Coords, decisions: &[Decision]) -> Vec<(Coords, Vec<Choice>)> {
    let depth = decisions.iter().map(|d| d.groups.len()).max().unwrap_or(1).max(1);
    let mut out: Vec<(Coords, Vec<Choice>)> = Vec::new();
    let push = |c: Coords, ch: Vec<Choice>, out: &mut Vec<(Coords, Vec<Choice>)>| {
        let same = out
            .last()
            .is_some_and(|(p, _)| p.iter().flatten().zip(c.iter().flatten()).all(|(a, b)| a.to_bits() == b.to_bits()));
        if !same {
            out.push((c, ch));
        }
    };
    for k in 0..depth {
        let mut c = *base;
        let mut choices = Vec::with_capacity(decisions.len());
        for d in decisions {
            let g = k.min(d.groups.len() - 1);
            c[d.joint.index()] = d.groups[g].value;
            choices.push(Choice::Group(g));
        }
        push(c, choices, &mut out);
    }
    if decisions.iter().any(|d| d.groups.len() > 1) {
        let mut c = *base;
        let mut choices = Vec::with_capacity(decisions.len());
        for d in decisions {
            if d.groups.len() > 1 {
                c[d.joint.index()] = d.memory;
                choices.push(Choice::Memory);
            } else {
                c[d.joint.index()] = d.groups[0].value;
                choices.push(Choice::Group(0));
            }
        }
        push(c, choices, &mut out);
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::joint::{Joint, Side};
    use proptest::prelude::*;

    fn cand(i: u8, rank: u32, v: [f64; 2]) -> Candidate {
        Candidate { source: if i == 0 { Source::Swarm } else { Source::Controller(i - 1) }, rank, value: v }
    }

    const KNEE: JointId = JointId { side: Side::Left, joint: Joint::Knee };

    #[test]
    fn agreeing_commands_merge_to_their_mean() {
        let d = decide(KNEE, [0.5, 0.0], vec![cand(0, 2, [0.60, 0.0]), cand(1, 1, [0.61, 0.0])], 0.02);
        assert_eq!(d.settled, Settled::Merged);
        assert_eq!(d.groups.len(), 1);
        assert!((d.groups[0].value[0] - 0.605).abs() < 1e-12);
        assert_eq!(d.groups[0].rank, 1);
    }

    #[test]
    fn antagonist_commands_are_settled_by_rank() {
        // Memory 0.5: the swarm flexes to 0.6, the controller extends to 0.4.
        let d = decide(KNEE, [0.5, 0.0], vec![cand(0, 2, [0.6, 0.0]), cand(1, 1, [0.4, 0.0])], 0.01);
        assert_eq!(d.settled, Settled::Antagonist);
        assert_eq!(d.candidates[d.groups[0].members[0]].source, Source::Controller(0));
        let d = decide(KNEE, [0.5, 0.0], vec![cand(0, 1, [0.6, 0.0]), cand(1, 2, [0.7, 0.0])], 0.01);
        assert_eq!(d.settled, Settled::Rank);
        assert_eq!(d.candidates[d.groups[0].members[0]].source, Source::Swarm);
    }

    #[test]
    fn postures_try_the_next_candidate_then_the_memory() {
        let d = decide(KNEE, [0.5, 0.0], vec![cand(0, 2, [0.6, 0.0]), cand(1, 1, [0.4, 0.0])], 0.01);
        let base = [[0.1, 0.0]; 6];
        let p = postures(&base, &[d]);
        let k = KNEE.index();
        assert_eq!(p.len(), 3);
        assert_eq!(p[0].0[k], [0.4, 0.0]);
        assert_eq!(p[1].0[k], [0.6, 0.0]);
        assert_eq!(p[2].0[k], [0.5, 0.0]);
        assert_eq!(p[2].1, vec![Choice::Memory]);
        // Only the decided joint changes.
        assert!(p.iter().all(|(c, _)| (0..6).filter(|&j| j != k).all(|j| c[j] == base[j])));
    }

    #[test]
    fn no_decisions_is_the_swarms_candidate_alone() {
        let base = [[0.1, 0.2]; 6];
        assert_eq!(postures(&base, &[]), vec![(base, vec![])]);
    }

    proptest! {
        /// Every candidate lands in exactly one group; groups come best rank first; the first
        /// choice is the highest-ranked candidate's group; every member agrees with its leader.
        #[test]
        fn groups_partition_the_candidates(
            vals in proptest::collection::vec((-1.0f64..1.0, -0.3f64..0.3), 1..6),
            tol in 0.0f64..0.5,
        ) {
            let cands: Vec<_> = vals.iter().enumerate()
                .map(|(i, v)| cand(i as u8, 1 + ((i * 7) % 11) as u32 + 11 * i as u32, [v.0, v.1]))
                .collect();
            let d = decide(KNEE, [0.0, 0.0], cands.clone(), tol);
            let mut seen: Vec<usize> = d.groups.iter().flat_map(|g| g.members.clone()).collect();
            seen.sort();
            prop_assert_eq!(seen, (0..cands.len()).collect::<Vec<_>>());
            prop_assert!(d.groups.windows(2).all(|w| w[0].rank < w[1].rank));
            let best = cands.iter().map(|c| c.rank).min().unwrap();
            prop_assert_eq!(d.groups[0].rank, best);
            for g in &d.groups {
                let lead = d.candidates[g.members[0]].value;
                prop_assert!(g.members.iter().all(|&m| agree(&lead, &d.candidates[m].value, tol)));
                prop_assert!(g.value[0] >= -1.0 && g.value[0] <= 1.0);
            }
            let ps = postures(&[[0.0; 2]; 6], std::slice::from_ref(&d));
            prop_assert_eq!(ps[0].0[KNEE.index()], d.groups[0].value);
        }
    }
}
