//! Decoding the bytes that carry enumerations: a garbled byte is a [`Malformed`] error naming the
//! field, the byte and what was expected, never undefined behaviour.

use crate::model::gait::{Goal, Phase, VetoReason};
use crate::model::joint::{JointId, Side};
use crate::model::walk::Support;

/// A byte that does not decode to the expected enumeration.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("malformed {what} {value}: expected one of {expected}")]
pub struct Malformed {
    /// Which field.
    pub what: &'static str,
    /// The byte received.
    pub value: u8,
    /// The accepted values.
    pub expected: &'static str,
}

/// Decodes a leg.
pub fn decode_side(v: u8) -> Result<Side, Malformed> {
    match v {
        0 => Ok(Side::Left),
        1 => Ok(Side::Right),
        _ => Err(Malformed { what: "side", value: v, expected: "0 (left), 1 (right)" }),
    }
}

/// Decodes a joint index.
pub fn decode_joint(v: u8) -> Result<JointId, Malformed> {
    JointId::from_index(v as usize).ok_or(Malformed { what: "joint", value: v, expected: "0 to 5" })
}

/// Decodes a support phase.
pub fn decode_phase(v: u8) -> Result<Phase, Malformed> {
    match v {
        0 => Ok(Phase::Double),
        1 => Ok(Phase::Single),
        _ => Err(Malformed { what: "phase", value: v, expected: "0 (double), 1 (single)" }),
    }
}

/// Decodes a phase's goal.
pub fn decode_goal(v: u8) -> Result<Goal, Malformed> {
    match v {
        0 => Ok(Goal::Shift),
        1 => Ok(Goal::Swing),
        2 => Ok(Goal::Centre),
        _ => Err(Malformed { what: "goal", value: v, expected: "0 (shift), 1 (swing), 2 (centre)" }),
    }
}

/// Decodes a veto reason byte (0 means "accepted").
pub fn decode_reason(v: u8) -> Result<Option<VetoReason>, Malformed> {
    if v == 0 {
        return Ok(None);
    }
    VetoReason::ALL.iter().copied().find(|r| *r as u8 == v).map(Some).ok_or(Malformed {
        what: "veto reason",
        value: v,
        expected: "0 to 10",
    })
}

/// The byte of a support: 0 both feet, 1 left, 2 right.
pub fn support_byte(s: Support) -> u8 {
    match s {
        Support::Both => 0,
        Support::One(Side::Left) => 1,
        Support::One(Side::Right) => 2,
    }
}

/// Decodes a support byte ([`support_byte`]).
pub fn decode_support(v: u8) -> Result<Support, Malformed> {
    match v {
        0 => Ok(Support::Both),
        1 => Ok(Support::One(Side::Left)),
        2 => Ok(Support::One(Side::Right)),
        _ => Err(Malformed { what: "support", value: v, expected: "0 (both), 1 (left), 2 (right)" }),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn garbled_bytes_are_errors() {
        assert!(decode_reason(99).is_err());
        assert_eq!(decode_reason(0), Ok(None));
        assert!(decode_joint(6).is_err());
        assert!(decode_support(3).is_err());
        for r in VetoReason::ALL {
            assert_eq!(decode_reason(r as u8), Ok(Some(r)));
        }
        for s in [Support::Both, Support::One(Side::Left), Support::One(Side::Right)] {
            assert_eq!(decode_support(support_byte(s)), Ok(s));
        }
    }
}
