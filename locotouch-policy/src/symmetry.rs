//! Left-right symmetry for PPO: the mirror of a task's observations and actions, and how the
//! update uses it (rsl_rl's `symmetry_cfg`: data augmentation and a mirror loss).
//!
//! A robot whose left and right are alike, in a task whose rewards do not tell them apart,
//! has a mirror image of every transition: the mirrored observation, the mirrored action, the
//! same reward. The mirror acts on a vector as a signed permutation ([`SignedPermutation`]:
//! entries swap sides, lateral components change sign), the same for every row, and applied
//! twice it is the identity. The environment knows its layout and builds the maps
//! ([`Mirror`]); this crate only applies them.
//!
//! - **Augmentation** ([`SymmetryConfig::augment`]): every mini-batch is doubled with its
//!   mirror image (actor and critic observations, the sampled actions; the old log-probs,
//!   advantages, returns and values repeated), the surrogate and value losses are means over
//!   both halves, and the KL that adapts the learning rate is the original half's, as rsl_rl
//!   does.
//! - **Mirror loss** ([`SymmetryConfig::mirror_loss_coef`]): the mean squared difference
//!   between the actor's mean action on the mirrored observations and the mirror of its mean
//!   on the originals (the latter held fixed), added to the loss with this weight.

use serde::{Deserialize, Serialize};

use crate::error::{PolicyError, Result};

/// A signed permutation of a vector's entries: `out[i] = sign[i] * in[source[i]]`.
///
/// ```
/// use locotouch_policy::SignedPermutation;
/// # fn main() -> Result<(), locotouch_policy::PolicyError> {
/// // Two entries that swap sides, and a lateral one that changes sign.
/// let m = SignedPermutation::new(vec![1, 0, 2], vec![false, false, true])?;
/// let mut out = [0.0; 3];
/// m.apply(&[1.0, 2.0, 3.0], &mut out);
/// assert_eq!(out, [2.0, 1.0, -3.0]);
/// assert!(m.is_involution());
/// # Ok(())
/// # }
/// ```
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(try_from = "SignedPermutationFields")]
pub struct SignedPermutation {
    source: Vec<usize>,
    negate: Vec<bool>,
}

impl SignedPermutation {
    /// The map `out[i] = (negate[i] ? -1 : 1) * in[source[i]]`; `source` must be a permutation
    /// of `0..n` and `negate` as long.
    pub fn new(source: Vec<usize>, negate: Vec<bool>) -> Result<Self> {
        if source.len() != negate.len() {
            return Err(PolicyError::Shape {
                what: "signed permutation signs".into(),
                expected: source.len(),
                got: negate.len(),
            });
        }
        let mut seen = vec![false; source.len()];
        for &s in &source {
            if s >= source.len() || seen[s] {
                return Err(PolicyError::InvalidConfig {
                    name: "signed permutation source",
                    value: s as f64,
                    reason: "must be a permutation of 0..n (each index once)",
                });
            }
            seen[s] = true;
        }
        Ok(Self { source, negate })
    }

    /// The identity on `n` entries.
    pub fn identity(n: usize) -> Self {
        Self {
            source: (0..n).collect(),
            negate: vec![false; n],
        }
    }

    /// Entries it maps.
    pub fn len(&self) -> usize {
        self.source.len()
    }

    /// Whether it maps no entry.
    pub fn is_empty(&self) -> bool {
        self.source.is_empty()
    }

    /// Where output `i` comes from.
    pub fn source(&self) -> &[usize] {
        &self.source
    }

    /// Whether output `i` changes sign.
    pub fn negated(&self) -> &[bool] {
        &self.negate
    }

    /// Whether applying it twice gives the identity (a mirror's must).
    pub fn is_involution(&self) -> bool {
        self.source
            .iter()
            .enumerate()
            .all(|(i, &s)| self.source[s] == i && self.negate[i] == self.negate[s])
    }

    /// The block-diagonal map of `parts` one after the other: part `k` acts on the entries
    /// after those of parts `0..k`.
    pub fn concat(parts: &[SignedPermutation]) -> Self {
        let mut source = Vec::new();
        let mut negate = Vec::new();
        let mut offset = 0;
        for p in parts {
            source.extend(p.source.iter().map(|s| s + offset));
            negate.extend_from_slice(&p.negate);
            offset += p.len();
        }
        Self { source, negate }
    }

    /// Writes the map of `input` into `out` (both [`SignedPermutation::len`] long; extra
    /// entries of a longer `out` are left alone).
    pub fn apply(&self, input: &[f32], out: &mut [f32]) {
        for ((o, &s), &neg) in out.iter_mut().zip(&self.source).zip(&self.negate) {
            let v = input[s];
            *o = if neg { -v } else { v };
        }
    }

    /// Doubles `rows` (rows of [`SignedPermutation::len`] entries): the map of every row
    /// after them, in order.
    pub fn extend_with_mirror(&self, rows: &mut Vec<f32>) {
        if self.is_empty() {
            return;
        }
        let start = rows.len();
        rows.resize(2 * start, 0.0);
        let (originals, mirrored) = rows.split_at_mut(start);
        self.map_rows(originals, mirrored);
    }

    /// Appends the map of every row of `rows` (rows of [`SignedPermutation::len`] entries)
    /// to `out`.
    pub fn append_rows(&self, rows: &[f32], out: &mut Vec<f32>) {
        if self.is_empty() {
            return;
        }
        let start = out.len();
        out.resize(start + rows.len(), 0.0);
        self.map_rows(rows, &mut out[start..]);
    }

    /// The map of each row of `rows` into the same row of `out` (rows of
    /// [`SignedPermutation::len`] entries, not empty).
    fn map_rows(&self, rows: &[f32], out: &mut [f32]) {
        let n = self.len();
        for (row, o) in rows.chunks_exact(n).zip(out.chunks_exact_mut(n)) {
            self.apply(row, o);
        }
    }
}

/// A [`SignedPermutation`] as written in a file, checked by [`SignedPermutation::new`] when
/// read (an index out of range or repeated is an error, not a panic when applied).
#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct SignedPermutationFields {
    source: Vec<usize>,
    negate: Vec<bool>,
}

impl TryFrom<SignedPermutationFields> for SignedPermutation {
    type Error = PolicyError;

    fn try_from(f: SignedPermutationFields) -> Result<Self> {
        SignedPermutation::new(f.source, f.negate)
    }
}

/// The left-right mirror of a task: the actor's and the critic's observations and the actions.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Mirror {
    /// The actor's observation.
    pub actor_obs: SignedPermutation,
    /// The critic's observation.
    pub critic_obs: SignedPermutation,
    /// The actions.
    pub actions: SignedPermutation,
}

impl Mirror {
    /// Checks the widths (actor inputs, critic inputs, actions) and that each map is its own
    /// inverse.
    pub fn validated(
        self,
        actor_inputs: usize,
        critic_inputs: usize,
        actions: usize,
    ) -> Result<Self> {
        for (what, map, n) in [
            (
                "mirror of the actor's observation",
                &self.actor_obs,
                actor_inputs,
            ),
            (
                "mirror of the critic's observation",
                &self.critic_obs,
                critic_inputs,
            ),
            ("mirror of the actions", &self.actions, actions),
        ] {
            if map.len() != n {
                return Err(PolicyError::Shape {
                    what: what.into(),
                    expected: n,
                    got: map.len(),
                });
            }
            if !map.is_involution() {
                return Err(PolicyError::InvalidConfig {
                    name: "mirror",
                    value: n as f64,
                    reason: "a mirror applied twice must give the identity",
                });
            }
        }
        Ok(self)
    }
}

/// How PPO uses a [`Mirror`]; both off by default (the update as without one, to the bit).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, Default)]
#[serde(default, deny_unknown_fields)]
pub struct SymmetryConfig {
    /// Double every mini-batch with its mirror image. Default false.
    pub augment: bool,
    /// Weight of the mirror loss (mean squared difference between the actor's mean on the
    /// mirrored observations and the mirror of its mean on the originals). Default 0 (off).
    pub mirror_loss_coef: f32,
}

impl SymmetryConfig {
    /// Whether the update needs a mirror.
    pub fn enabled(&self) -> bool {
        self.augment || self.mirror_loss_coef > 0.0
    }

    /// Checks the mirror loss's weight.
    pub fn validated(self) -> Result<Self> {
        if !(self.mirror_loss_coef.is_finite() && self.mirror_loss_coef >= 0.0) {
            return Err(PolicyError::InvalidConfig {
                name: "symmetry.mirror_loss_coef",
                value: f64::from(self.mirror_loss_coef),
                reason: "must be finite and >= 0",
            });
        }
        Ok(self)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_signed_permutation_rejects_repeats_and_mismatched_signs() {
        assert!(SignedPermutation::new(vec![0, 0], vec![false, false]).is_err());
        assert!(SignedPermutation::new(vec![0, 2], vec![false, false]).is_err());
        assert!(SignedPermutation::new(vec![1, 0], vec![false]).is_err());
        let not_a_mirror = SignedPermutation::new(vec![1, 2, 0], vec![false; 3]).unwrap();
        assert!(!not_a_mirror.is_involution());
        let mirror = SignedPermutation::new(vec![1, 0], vec![true, true]).unwrap();
        assert!(mirror.is_involution());
        // Signs that differ across a swapped pair are not an involution.
        assert!(
            !SignedPermutation::new(vec![1, 0], vec![true, false])
                .unwrap()
                .is_involution()
        );
    }

    #[test]
    fn concatenated_maps_act_on_their_own_blocks_and_rows_map_alike() {
        let a = SignedPermutation::new(vec![1, 0], vec![false, false]).unwrap();
        let b = SignedPermutation::new(vec![0], vec![true]).unwrap();
        let m = SignedPermutation::concat(&[a, b]);
        assert_eq!(m.len(), 3);
        let mut out = Vec::new();
        m.append_rows(&[1.0, 2.0, 3.0, 4.0, 5.0, 6.0], &mut out);
        assert_eq!(out, [2.0, 1.0, -3.0, 5.0, 4.0, -6.0]);
        let mut twice = Vec::new();
        m.append_rows(&out, &mut twice);
        assert_eq!(twice, [1.0, 2.0, 3.0, 4.0, 5.0, 6.0]);
        let mut doubled = vec![1.0, 2.0, 3.0];
        m.extend_with_mirror(&mut doubled);
        assert_eq!(doubled, [1.0, 2.0, 3.0, 2.0, 1.0, -3.0]);
    }

    #[test]
    fn a_signed_permutation_read_from_json_is_checked_as_one_built() {
        let m = SignedPermutation::new(vec![1, 0, 2], vec![false, false, true]).unwrap();
        let json = serde_json::to_string(&m).unwrap();
        assert_eq!(serde_json::from_str::<SignedPermutation>(&json).unwrap(), m);
        for bad in [
            r#"{"source":[0,5],"negate":[false,false]}"#,
            r#"{"source":[0,0],"negate":[false,false]}"#,
            r#"{"source":[1,0],"negate":[false]}"#,
            r#"{"source":[1,0],"negate":[false,false],"extra":1}"#,
        ] {
            assert!(
                serde_json::from_str::<SignedPermutation>(bad).is_err(),
                "{bad}"
            );
        }
    }

    #[test]
    fn a_mirror_of_the_wrong_width_is_refused_with_the_width() {
        let m = Mirror {
            actor_obs: SignedPermutation::identity(4),
            critic_obs: SignedPermutation::identity(5),
            actions: SignedPermutation::identity(2),
        };
        assert!(m.clone().validated(4, 5, 2).is_ok());
        let e = m.validated(4, 6, 2).unwrap_err().to_string();
        assert!(e.contains("critic") && e.contains('6'), "{e}");
        assert!(
            SymmetryConfig {
                mirror_loss_coef: -1.0,
                ..SymmetryConfig::default()
            }
            .validated()
            .is_err()
        );
    }
}
