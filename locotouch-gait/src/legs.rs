//! The leg order, defined once for the whole workspace: FR, FL, RR, RL.

use serde::{Deserialize, Serialize};

/// A leg of a quadruped. The discriminant is the leg's index in every per-leg array of the
/// workspace (contacts, air times, joint blocks of 3 in hip, thigh, calf order).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
pub enum Leg {
    /// Front right.
    FR = 0,
    /// Front left.
    FL = 1,
    /// Rear right.
    RR = 2,
    /// Rear left.
    RL = 3,
}

impl Leg {
    /// All legs in index order: FR, FL, RR, RL.
    pub const ALL: [Leg; 4] = [Leg::FR, Leg::FL, Leg::RR, Leg::RL];

    /// The two diagonal (trotting) pairs: (FR, RL) and (FL, RR).
    pub const DIAGONAL_PAIRS: [(Leg, Leg); 2] = [(Leg::FR, Leg::RL), (Leg::FL, Leg::RR)];

    /// The four lateral (non-diagonal) pairs: (FR, FL), (FL, RL), (RL, RR), (RR, FR).
    pub const LATERAL_PAIRS: [(Leg, Leg); 4] = [
        (Leg::FR, Leg::FL),
        (Leg::FL, Leg::RL),
        (Leg::RL, Leg::RR),
        (Leg::RR, Leg::FR),
    ];

    /// The index of this leg in per-leg arrays.
    #[inline]
    pub const fn index(self) -> usize {
        self as usize
    }

    /// The leg's short name, `"FR"` etc.
    pub const fn name(self) -> &'static str {
        match self {
            Leg::FR => "FR",
            Leg::FL => "FL",
            Leg::RR => "RR",
            Leg::RL => "RL",
        }
    }

    /// True for the two right legs.
    pub const fn is_right(self) -> bool {
        matches!(self, Leg::FR | Leg::RR)
    }

    /// The leg on the other side (FR and FL, RR and RL): where this leg is in the robot's
    /// mirror image about its sagittal plane.
    pub const fn mirrored(self) -> Leg {
        match self {
            Leg::FR => Leg::FL,
            Leg::FL => Leg::FR,
            Leg::RR => Leg::RL,
            Leg::RL => Leg::RR,
        }
    }
}

impl std::fmt::Display for Leg {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}
