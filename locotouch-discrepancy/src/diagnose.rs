//! The sensor-tier diagnosis: which effects the measured maps call for.
//!
//! Model selection over the candidate library, after the design in the project's reference:
//! 1. the recording is split into alternating time blocks, one half to fit, one held out;
//! 2. every candidate of the library is rendered on top of the current model and scored by the
//!    likelihood ratio of a two-rate flip channel on the fit half (each kind at its best grid
//!    value, refined locally for continuous parameters);
//! 3. the critical value is calibrated by parametric bootstrap from the current model (fresh
//!    flips on its own noise-free maps, every candidate refitted, the family-wise maximum);
//! 4. the best candidate is accepted only if it beats that critical value, is not at a bound of
//!    its grid, and lowers the held-out gap by more than twice its paired standard error;
//! 5. when nothing passes, the residual is tested for structure (per-taxel dispersion and
//!    frame-to-frame persistence against independent flips). Unstructured excess is a flip
//!    rate (`random_flips`); structured excess is reported as unexplained, with where it is and
//!    the closest partial match. A wrong effect is never claimed.

use locotouch_tactile::TaxelMap;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use super::calibrate::{Calibration, CalibrationConfig};
use super::fit::Agreement;
use super::sensor::{ForceTimeline, SensorEffect, SensorModel, SensorRenderer, WorldTrace};
use super::timing::{GainInterval, RowDelayProfile, bootstrap_gain, row_delay_profile};
use crate::error::{DiscrepancyError, Result};

/// The kinds of sensor effect the library offers (each with its parameter grid).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum EffectKind {
    /// [`SensorEffect::Latency`].
    Latency,
    /// [`SensorEffect::ContactSpread`].
    ContactSpread,
    /// [`SensorEffect::DeadRow`].
    DeadRow,
    /// [`SensorEffect::DeadColumn`].
    DeadColumn,
    /// [`SensorEffect::RowScanSkew`].
    RowScanSkew,
    /// [`SensorEffect::ThresholdScale`].
    ThresholdScale,
    /// [`SensorEffect::Crosstalk`].
    Crosstalk,
    /// [`SensorEffect::Hysteresis`].
    Hysteresis,
    /// [`SensorEffect::RandomFlips`] (decided from the residual, not by a grid).
    RandomFlips,
}

impl EffectKind {
    /// Every kind.
    pub const ALL: [EffectKind; 9] = [
        Self::Latency,
        Self::ContactSpread,
        Self::DeadRow,
        Self::DeadColumn,
        Self::RowScanSkew,
        Self::ThresholdScale,
        Self::Crosstalk,
        Self::Hysteresis,
        Self::RandomFlips,
    ];

    fn of(e: &SensorEffect) -> Self {
        match e {
            SensorEffect::Latency { .. } => Self::Latency,
            SensorEffect::ContactSpread { .. } => Self::ContactSpread,
            SensorEffect::DeadRow { .. } => Self::DeadRow,
            SensorEffect::DeadColumn { .. } => Self::DeadColumn,
            SensorEffect::RowScanSkew { .. } => Self::RowScanSkew,
            SensorEffect::ThresholdScale { .. } => Self::ThresholdScale,
            SensorEffect::Crosstalk { .. } => Self::Crosstalk,
            SensorEffect::Hysteresis { .. } => Self::Hysteresis,
            SensorEffect::RandomFlips { .. } => Self::RandomFlips,
        }
    }

    /// Whether the kind has one continuous parameter (refined around its best grid value).
    fn continuous(self) -> bool {
        !matches!(self, Self::DeadRow | Self::DeadColumn | Self::RandomFlips)
    }

    /// The effect with continuous parameter `x` (grid units of [`EffectKind::grid`]).
    fn at(self, x: f64, base: &SensorModel) -> Option<SensorEffect> {
        Some(match self {
            Self::Latency => SensorEffect::Latency { seconds: x },
            Self::ContactSpread => SensorEffect::ContactSpread {
                footprint_x_m: base.footprint_x_m * x,
                footprint_y_m: base.footprint_y_m * x,
            },
            Self::RowScanSkew => SensorEffect::RowScanSkew { seconds_per_row: x },
            Self::ThresholdScale => SensorEffect::ThresholdScale { factor: x },
            Self::Crosstalk => SensorEffect::Crosstalk { fraction: x },
            Self::Hysteresis => SensorEffect::Hysteresis { fraction: x },
            Self::DeadRow | Self::DeadColumn | Self::RandomFlips => return None,
        })
    }

    /// The grid of parameter values tried, for a `rows x cols` sensor at `rate_hz`, as
    /// (value, effect) pairs; continuous kinds in increasing value.
    fn grid(
        self,
        base: &SensorModel,
        rows: usize,
        cols: usize,
        rate_hz: f64,
    ) -> Vec<(f64, SensorEffect)> {
        let frame = 1.0 / rate_hz;
        let values: Vec<f64> = match self {
            // Up to 8 frames, in quarter frames.
            Self::Latency => (1..=32).map(|k| 0.25 * frame * f64::from(k)).collect(),
            // Footprints from 0.6 to 1.8 times the model's.
            Self::ContactSpread => (0..=12)
                .map(|k| 0.6 + 0.1 * f64::from(k))
                .filter(|s| (s - 1.0).abs() > 1e-9)
                .collect(),
            // Up to 0.4 frames per row (6.8 frames over the 17 rows).
            Self::RowScanSkew => (1..=8).map(|k| 0.05 * frame * f64::from(k)).collect(),
            Self::ThresholdScale => {
                [0.3, 0.4, 0.5, 0.6, 0.7, 0.8, 1.25, 1.5, 2.0, 3.0, 5.0, 8.0].to_vec()
            }
            Self::Crosstalk => [0.01, 0.02, 0.04, 0.08, 0.15, 0.3].to_vec(),
            Self::Hysteresis => [0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7, 0.8].to_vec(),
            Self::DeadRow => {
                return (1..=rows)
                    .map(|row| (row as f64, SensorEffect::DeadRow { row }))
                    .collect();
            }
            Self::DeadColumn => {
                return (1..=cols)
                    .map(|column| (column as f64, SensorEffect::DeadColumn { column }))
                    .collect();
            }
            Self::RandomFlips => return Vec::new(),
        };
        values
            .into_iter()
            .filter_map(|x| self.at(x, base).map(|e| (x, e)))
            .collect()
    }
}

/// Settings of the diagnosis.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct DiagnosisConfig {
    /// The candidate library. Default: every [`EffectKind`].
    pub library: Vec<EffectKind>,
    /// Most effects added. Default 4.
    pub max_effects: usize,
    /// Bootstrap replicates for the critical value. Default 60.
    pub bootstrap: usize,
    /// Length of the alternating fit / held-out blocks, s. Default 1.0.
    pub block_s: f64,
    /// A residual-structure z score above this is structure. Default 5.
    pub structure_z: f64,
    /// Seed of the bootstrap and the noise-floor estimate.
    pub seed: u64,
    /// Fit the baseline's footprint and threshold to the recording before judging effects
    /// (`contact_spread` and `threshold_scale` are then calibration, not effects). Default
    /// true; false for a baseline already calibrated on a healthy recording of the skin.
    pub calibrate: bool,
    /// With `calibrate` off (a baseline calibrated on a healthy reference recording of the
    /// skin), refit the threshold to this recording all the same and keep the baseline's
    /// footprint: a footprint that differs is then an effect (`contact_spread`), a threshold
    /// that differs is reported in the calibration (a readout gain that drifts from session to
    /// session), and `threshold_scale` is not searched. On the binary maps of a smooth contact a
    /// wider contact and a lower threshold widen the footprint alike, so a skin whose contact
    /// mechanics are not the model's reads a wider contact as both; the footprint is what the
    /// reference pins. Default false (`threshold_scale` an effect like any other); `sim_gap
    /// --calibrate-on` sets it.
    pub refit_threshold: bool,
    /// How the calibration searches.
    pub calibration: CalibrationConfig,
}

impl Default for DiagnosisConfig {
    fn default() -> Self {
        Self {
            library: EffectKind::ALL.to_vec(),
            max_effects: 4,
            bootstrap: 60,
            block_s: 1.0,
            structure_z: 5.0,
            seed: 0,
            calibrate: true,
            refit_threshold: false,
            calibration: CalibrationConfig::default(),
        }
    }
}

/// One accepted effect and what it bought.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Step {
    /// The effect as added.
    pub effect: SensorEffect,
    /// Its likelihood-ratio statistic on the fit half.
    pub lr: f64,
    /// The bootstrap critical value it beat.
    pub critical_lr: f64,
    /// Held-out gap before and after adding it.
    pub holdout_gap_before: f64,
    /// Held-out gap after adding it.
    pub holdout_gap_after: f64,
}

/// A candidate that was tried and not accepted.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Rejected {
    /// The effect at its best parameters.
    pub effect: SensorEffect,
    /// Its likelihood-ratio statistic.
    pub lr: f64,
    /// Share of the held-out excess gap (over the noise floor) it removes, 0..1 (negative: it
    /// makes things worse).
    pub explains: f64,
    /// Why it was not accepted.
    pub reason: String,
}

/// Where the remaining disagreement is.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
pub struct Residual {
    /// Disagreement rate per row (1..=rows).
    pub per_row: Vec<f64>,
    /// Disagreement rate per column.
    pub per_column: Vec<f64>,
    /// Disagreement rate per taxel, row-major.
    pub per_taxel: Vec<f64>,
    /// Share of disagreements that are "measured on, model off".
    pub measured_on_share: f64,
    /// Gap per time block (start time s, gap).
    pub per_block: Vec<(f64, f64)>,
    /// Gap per object-speed bin (upper edge m/s, gap, frames).
    pub per_speed: Vec<(f64, f64, usize)>,
    /// Dispersion of the per-taxel counts against independent flips, z score.
    pub taxel_dispersion_z: f64,
    /// Frame-to-frame persistence of residuals against independent flips, z score.
    pub persistence_z: f64,
    /// Share of the readings at the simulated contact's edge (a 3 x 3 neighbourhood with both
    /// pressed and unpressed taxels), where a contact model of another form disagrees.
    #[serde(default)]
    pub edge_share: f64,
    /// Disagreement rate at the edge.
    #[serde(default)]
    pub edge_rate: f64,
    /// Disagreement rate away from the edge (the dispersion and persistence scores are of
    /// these readings).
    #[serde(default)]
    pub off_edge_rate: f64,
    /// Readings away from the edge.
    #[serde(default)]
    pub off_edge_readings: f64,
    /// The edge's disagreements beyond the flips, per reading of the whole map: the model-form
    /// misfit.
    #[serde(default)]
    pub edge_excess: f64,
    /// Edge disagreement rate in the slowest third of the frames (object speed).
    #[serde(default)]
    pub edge_rate_slow: f64,
    /// Edge disagreement rate in the fastest third.
    #[serde(default)]
    pub edge_rate_fast: f64,
}

/// An effect accepted on the way and removed from the final model.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Dropped {
    /// The step that added it.
    pub step: Step,
    /// Why it left.
    pub reason: String,
}

/// The smallest effect of one kind that the recording could have shown beside the final model
/// (against the sensor's noise alone: the final model's own maps with the effect, read through
/// its flip rate, would pass the search's gates: the likelihood ratio above the last step's
/// bootstrap critical value, and the held-out gain above twice its standard error).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SensorDetectionLimit {
    /// The kind.
    pub kind: EffectKind,
    /// For a continuous kind: the smallest value that would show (the first of its search
    /// grid that does, refined by four halvings towards the last that does not; for a contact
    /// spread or threshold scale, one limit each way from the model's); `None` when none up
    /// to [`SensorDetectionLimit::largest_tried`] would.
    pub smallest: Option<SensorEffect>,
    /// For a continuous kind: the largest (farthest) value tried.
    pub largest_tried: Option<SensorEffect>,
    /// For a dead row or column: the lines (1-based) whose death would show (the others carry
    /// too little contact in this recording, or are dead in the model already).
    pub lines: Vec<usize>,
}

impl std::fmt::Display for SensorDetectionLimit {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match (self.kind, &self.smallest, &self.largest_tried) {
            (EffectKind::DeadRow | EffectKind::DeadColumn, _, _) => {
                let what = if self.kind == EffectKind::DeadRow {
                    "a dead row"
                } else {
                    "a dead column"
                };
                if self.lines.is_empty() {
                    write!(f, "{what} nowhere")
                } else {
                    write!(f, "{what} at {}", line_ranges(&self.lines))
                }
            }
            (_, Some(e), _) => write!(f, "{e}"),
            (_, None, Some(e)) => write!(f, "no {} up to {e}", e.name()),
            (k, None, None) => write!(f, "no {k:?}"),
        }
    }
}

/// "1-3, 5, 9-12" for sorted 1-based lines.
fn line_ranges(lines: &[usize]) -> String {
    let mut parts: Vec<String> = Vec::new();
    let mut i = 0;
    while i < lines.len() {
        let mut j = i;
        while j + 1 < lines.len() && lines[j + 1] == lines[j] + 1 {
            j += 1;
        }
        parts.push(if j == i {
            lines[i].to_string()
        } else {
            format!("{}-{}", lines[i], lines[j])
        });
        i = j + 1;
    }
    parts.join(", ")
}

/// An explanation that fits almost as well as the one named, and why it was not taken.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Alternative {
    /// Its effects, in place of the named ones they compete with.
    pub effects: Vec<SensorEffect>,
    /// The named effects it competes with.
    pub instead_of: Vec<SensorEffect>,
    /// Held-out gap with it in place of the named effects.
    pub holdout_gap: f64,
    /// Held-out gap with the named effects.
    pub named_holdout_gap: f64,
    /// Held-out gain of the named explanation over this one (positive: the named disagrees
    /// less), with its block-bootstrap interval.
    pub named_gain: GainInterval,
    /// Why the named explanation was kept.
    pub reason: String,
}

/// Two explanations the recording cannot tell apart: against a reference, a threshold that
/// moved (a readout gain that drifts) and a contact that spread both widen binary
/// footprints. Reported together, with the range of pairs that fit alike, never as "nothing".
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Confounded {
    /// The explanations that fit alike, each alone: here `threshold_scale` (the threshold
    /// refitted to the recording, over the reference's) and `contact_spread` (the threshold
    /// held at the reference's).
    pub effects: Vec<SensorEffect>,
    /// Pairs along the ridge between them that fit the held-out data alike (the best's
    /// held-out gain over each not supported by the block bootstrap): footprint scale over the
    /// reference's, threshold scale over the reference's, held-out gap.
    pub ridge: Vec<[f64; 3]>,
    /// Why they are reported together.
    pub reason: String,
}

/// Where a running diagnosis is, for a progress bar: stage `done` of `total` has begun.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Progress {
    /// What it is doing.
    pub stage: &'static str,
    /// Stages begun before this one.
    pub done: usize,
    /// Stages in all (the search's steps counted at [`DiagnosisConfig::max_effects`]; it may
    /// end early and jump).
    pub total: usize,
}

impl Progress {
    fn new(stage: &'static str, done: usize, total: usize) -> Self {
        Self { stage, done, total }
    }
}

/// What the diagnosis found.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Diagnosis {
    /// Held-out gap of the baseline as given (before calibration): mean fraction of taxels
    /// that disagree per frame.
    pub gap_before: f64,
    /// Held-out gap of the final model.
    pub gap_after: f64,
    /// The same figure expected from the final model's sensor noise alone.
    pub noise_floor: f64,
    /// Standard deviation of that expectation over bootstrap replicates.
    pub noise_floor_sd: f64,
    /// The disagreement at the contact's edge beyond the noise that no effect explains and
    /// that does not grow with the object's speed: the contact model's form is not the
    /// skin's. Reported apart: a gap at `noise_floor + model_form_floor` is "nothing missing".
    pub model_form_floor: f64,
    /// The calibration (with [`DiagnosisConfig::calibrate`]): the baseline's footprint and
    /// threshold fitted to this skin, and which are far from the nominal.
    pub calibration: Option<Calibration>,
    /// The effects added, in order.
    pub effects: Vec<SensorEffect>,
    /// True when structured disagreement remains that no candidate explains.
    pub unexplained: bool,
    /// The accepted steps.
    pub steps: Vec<Step>,
    /// The best candidates that were not accepted at the last step, best first.
    pub rejected: Vec<Rejected>,
    /// With the verdict unexplained, the effects that removed less than half of the excess
    /// present when they were added: partial explanations. They stay in
    /// [`Diagnosis::effects`] and the model (their held-out gain holds); the word is about the
    /// explanation, not a reason to drop them.
    pub partial: Vec<Step>,
    /// Effects accepted on the way whose held-out gain did not hold in the final model.
    pub dropped: Vec<Dropped>,
    /// Explanations that fit almost as well as the named effects, with their held-out gaps
    /// and why they were not taken (a latency against a latency with a row scan skew).
    #[serde(default)]
    pub alternatives: Vec<Alternative>,
    /// With a timing effect found: the delay each row calls for and the line through them
    /// (flat for a latency, rising for a row scan skew).
    #[serde(default)]
    pub row_delay_profile: Option<RowDelayProfile>,
    /// Explanations this recording cannot tell apart, reported together.
    #[serde(default)]
    pub confounded: Vec<Confounded>,
    /// Per kind not named, the smallest effect this recording could have shown (so that
    /// "nothing more" has a number).
    #[serde(default)]
    pub detection_limits: Vec<SensorDetectionLimit>,
    /// The residual of the final model (held-out half).
    pub residual_after: Residual,
    /// The residual of the baseline (held-out half).
    pub residual_before: Residual,
    /// The final model (what the simulator loads).
    pub model: SensorModel,
    /// One paragraph for people.
    pub verdict: String,
}

/// Flat reading-level data of one recording, split into halves.
struct Data<'a> {
    trace: &'a WorldTrace,
    measured: &'a [TaxelMap],
    fit_frames: Vec<usize>,
    holdout_frames: Vec<usize>,
    /// The time block of every frame (`DiagnosisConfig::block_s`), for block bootstraps.
    block_of: Vec<usize>,
    taxels: usize,
    cols: usize,
}

fn counts(sim: &[TaxelMap], measured: &[TaxelMap], frames: &[usize]) -> Agreement {
    let mut a = Agreement::default();
    for &k in frames {
        for (x, y) in sim[k].bits().iter().zip(measured[k].bits()) {
            a.count(*x, *y);
        }
    }
    a
}

/// Per-frame disagreement fractions over `frames`.
pub(super) fn frame_gaps(sim: &[TaxelMap], measured: &[TaxelMap], frames: &[usize]) -> Vec<f64> {
    frames
        .iter()
        .map(|&k| {
            let bits = sim[k].bits();
            let d = bits
                .iter()
                .zip(measured[k].bits())
                .filter(|(a, b)| a != b)
                .count();
            d as f64 / bits.len().max(1) as f64
        })
        .collect()
}

/// Mean of `v` (0 when empty).
pub(super) fn mean(v: &[f64]) -> f64 {
    if v.is_empty() {
        0.0
    } else {
        v.iter().sum::<f64>() / v.len() as f64
    }
}

fn sd(v: &[f64]) -> f64 {
    if v.len() < 2 {
        return 0.0;
    }
    let m = mean(v);
    (v.iter().map(|x| (x - m) * (x - m)).sum::<f64>() / (v.len() - 1) as f64).sqrt()
}

/// A candidate rendered, with the readings where it differs from the current model.
struct Rendered {
    effect: SensorEffect,
    value: f64,
    maps: Vec<TaxelMap>,
    /// (frame, taxel, candidate bit) where the candidate differs from the current model on
    /// the fit half.
    diff: Vec<(usize, usize, bool)>,
    lr: f64,
}

fn render(model: &SensorModel, trace: &WorldTrace) -> Result<Vec<TaxelMap>> {
    SensorRenderer::new(model.clone())?.render_noise_free(trace)
}

impl Data<'_> {
    fn rendered(
        &self,
        model: &SensorModel,
        current: &[TaxelMap],
        l0: f64,
        effect: SensorEffect,
        value: f64,
        timeline: Option<&ForceTimeline>,
    ) -> Result<Rendered> {
        let maps = match effect {
            // A dead line is the current maps with the line read 0 (the threshold stage's
            // state is the forces', before the dead lines): no replay.
            SensorEffect::DeadRow { row } if (1..=self.taxels / self.cols).contains(&row) => {
                let mut maps = current.to_vec();
                for m in &mut maps {
                    m.bits_mut()[(row - 1) * self.cols..row * self.cols].fill(false);
                }
                maps
            }
            SensorEffect::DeadColumn { column } if (1..=self.cols).contains(&column) => {
                let mut maps = current.to_vec();
                for m in &mut maps {
                    for r in m.bits_mut().chunks_mut(self.cols) {
                        r[column - 1] = false;
                    }
                }
                maps
            }
            // A timing candidate reads the current footprint's force timeline (a skew would
            // replay every frame once per row).
            _ if is_timing(&effect) && timeline.is_some() => {
                let tl = timeline.ok_or(DiscrepancyError::InvalidConfig {
                    name: "timeline",
                    value: 0.0,
                    reason: "missing",
                })?;
                SensorRenderer::new(model.with(&effect))?.render_noise_free_with(self.trace, tl)?
            }
            _ => render(&model.with(&effect), self.trace)?,
        };
        let lr = 2.0 * (counts(&maps, self.measured, &self.fit_frames).log_likelihood() - l0);
        let mut diff = Vec::new();
        for &k in &self.fit_frames {
            for (t, (a, b)) in maps[k].bits().iter().zip(current[k].bits()).enumerate() {
                if a != b {
                    diff.push((k, t, *a));
                }
            }
        }
        Ok(Rendered {
            effect,
            value,
            maps,
            diff,
            lr,
        })
    }

    /// Object speed at frame `k` (from the previous frame), m/s.
    fn speed(&self, k: usize, rate_hz: f64) -> f64 {
        if k == 0 {
            return 0.0;
        }
        let a = self.trace.object_in_base[k - 1].translation.vector;
        let b = self.trace.object_in_base[k].translation.vector;
        (b - a).norm() * rate_hz
    }

    fn residual(
        &self,
        sim: &[TaxelMap],
        frames: &[usize],
        rate_hz: f64,
        model: &SensorModel,
    ) -> Residual {
        let rows = self.taxels / self.cols;
        let cols = self.cols;
        let p = model.flip_rate;
        // The model's dead lines read 0 in the model and in a recording that has them: they
        // never disagree, and counted beside live taxels they would read as structure (a
        // rate of 0 among taxels at the flip rate).
        let dead: Vec<bool> = (0..self.taxels).map(|t| model.is_dead(t, cols)).collect();
        let mut per_taxel = vec![0.0; self.taxels];
        // Off-edge: readings per taxel and disagreements there.
        let mut off_n = vec![0.0f64; self.taxels];
        let mut off_k = vec![0.0f64; self.taxels];
        let (mut edge_n, mut edge_k) = (0.0f64, 0.0f64);
        let mut measured_on = 0usize;
        let mut total = 0usize;
        let (mut persist, mut pairs_both_off) = (0usize, 0usize);
        let mut prev_off_wrong: Vec<Option<bool>> = vec![None; self.taxels];
        let mut edge_rate_frames: Vec<(f64, f64)> = Vec::with_capacity(frames.len());
        let mut last_frame: Option<usize> = None;
        let mut edge = vec![false; self.taxels];
        for &k in frames {
            if last_frame.is_none_or(|l| l + 1 != k) {
                prev_off_wrong.iter_mut().for_each(|x| *x = None);
            }
            last_frame = Some(k);
            contact_edges(sim[k].bits(), rows, cols, &mut edge);
            let (mut fe_n, mut fe_k) = (0.0, 0.0);
            for t in 0..self.taxels {
                let (s, m) = (sim[k].bits()[t], self.measured[k].bits()[t]);
                let wrong = s != m;
                if wrong {
                    per_taxel[t] += 1.0;
                    total += 1;
                    if m {
                        measured_on += 1;
                    }
                }
                if dead[t] {
                    continue;
                }
                if edge[t] {
                    fe_n += 1.0;
                    fe_k += f64::from(u8::from(wrong));
                    prev_off_wrong[t] = None;
                } else {
                    off_n[t] += 1.0;
                    off_k[t] += f64::from(u8::from(wrong));
                    if let Some(was) = prev_off_wrong[t] {
                        pairs_both_off += 1;
                        if was && wrong {
                            persist += 1;
                        }
                    }
                    prev_off_wrong[t] = Some(wrong);
                }
            }
            edge_n += fe_n;
            edge_k += fe_k;
            if fe_n > 0.0 {
                edge_rate_frames.push((self.speed(k, rate_hz), fe_k / fe_n));
            }
        }
        let n = frames.len().max(1) as f64;
        // Off-edge: dispersion of the per-taxel counts against one common rate (binomial),
        // and persistence of a disagreement at a taxel into the next frame.
        let off_total_n: f64 = off_n.iter().sum();
        let off_total_k: f64 = off_k.iter().sum();
        let q = if off_total_n > 0.0 {
            off_total_k / off_total_n
        } else {
            0.0
        };
        let mut x2 = 0.0;
        let mut dof = 0.0;
        for (nt, kt) in off_n.iter().zip(&off_k) {
            let var = nt * q * (1.0 - q);
            if var > 0.0 {
                x2 += (kt - nt * q).powi(2) / var;
                dof += 1.0;
            }
        }
        let dispersion_z = if dof > 1.0 {
            (x2 - (dof - 1.0)) / (2.0 * (dof - 1.0)).sqrt()
        } else {
            0.0
        };
        let expected = pairs_both_off as f64 * q * q;
        let persistence_z = if expected > 0.0 {
            (persist as f64 - expected) / expected.sqrt().max(1.0)
        } else {
            0.0
        };
        // Edge readings against speed: the slowest and the fastest third of the frames.
        edge_rate_frames.sort_by(|a, b| a.0.total_cmp(&b.0));
        let third = edge_rate_frames.len() / 3;
        let slow = mean(
            &edge_rate_frames[..third]
                .iter()
                .map(|x| x.1)
                .collect::<Vec<_>>(),
        );
        let fast = mean(
            &edge_rate_frames[edge_rate_frames.len() - third..]
                .iter()
                .map(|x| x.1)
                .collect::<Vec<_>>(),
        );
        let per_row = (0..rows)
            .map(|r| per_taxel[r * cols..(r + 1) * cols].iter().sum::<f64>() / (n * cols as f64))
            .collect();
        let per_column = (0..cols)
            .map(|c| (0..rows).map(|r| per_taxel[r * cols + c]).sum::<f64>() / (n * rows as f64))
            .collect();
        // Per time block and per object speed.
        let gaps = frame_gaps(sim, self.measured, frames);
        let mut blocks: Vec<(f64, Vec<f64>)> = Vec::new();
        for (g, &k) in gaps.iter().zip(frames) {
            let t0 = self.trace.t_s[k].floor();
            match blocks.last_mut() {
                Some((t, v)) if (*t - t0).abs() < 1e-9 => v.push(*g),
                _ => blocks.push((t0, vec![*g])),
            }
        }
        let edges = [0.02, 0.05, 0.1, 0.2, f64::INFINITY];
        let mut speed: Vec<(f64, Vec<f64>)> = edges.iter().map(|e| (*e, Vec::new())).collect();
        for (g, &k) in gaps.iter().zip(frames) {
            let v = self.speed(k, rate_hz);
            if let Some(bin) = speed.iter_mut().find(|(e, _)| v <= *e) {
                bin.1.push(*g);
            }
        }
        let all = n * self.taxels as f64;
        Residual {
            per_row,
            per_column,
            per_taxel: per_taxel.iter().map(|c| c / n).collect(),
            measured_on_share: if total > 0 {
                measured_on as f64 / total as f64
            } else {
                0.0
            },
            per_block: blocks.into_iter().map(|(t, v)| (t, mean(&v))).collect(),
            per_speed: speed
                .into_iter()
                .filter(|(_, v)| !v.is_empty())
                .map(|(e, v)| (e, mean(&v), v.len()))
                .collect(),
            taxel_dispersion_z: dispersion_z,
            persistence_z,
            edge_share: edge_n / all,
            edge_rate: if edge_n > 0.0 { edge_k / edge_n } else { 0.0 },
            off_edge_rate: q,
            off_edge_readings: off_total_n,
            edge_excess: ((edge_k - p * edge_n) / all).max(0.0),
            edge_rate_slow: slow,
            edge_rate_fast: fast,
        }
    }
}

/// Marks the taxels at the simulated contact's edge: those whose 3 x 3 neighbourhood holds
/// both a pressed and an unpressed taxel (both sides of the boundary). A model whose contact
/// mechanics differ from the skin's disagrees there; what it gets wrong elsewhere is not a
/// matter of the contact's form.
fn contact_edges(bits: &[bool], rows: usize, cols: usize, edge: &mut [bool]) {
    for r in 0..rows {
        for c in 0..cols {
            let (mut on, mut off) = (false, false);
            for rr in r.saturating_sub(1)..(r + 2).min(rows) {
                for cc in c.saturating_sub(1)..(c + 2).min(cols) {
                    if bits[rr * cols + cc] {
                        on = true;
                    } else {
                        off = true;
                    }
                }
            }
            edge[r * cols + c] = on && off;
        }
    }
}

/// Splits a recording into alternating `block_s` blocks: (fit frames, held-out frames).
pub(super) fn split(
    trace: &WorldTrace,
    measured: &[TaxelMap],
    block_s: f64,
) -> Result<(Vec<usize>, Vec<usize>)> {
    if measured.len() != trace.len() {
        return Err(DiscrepancyError::Size {
            what: "measured maps",
            expected: trace.len(),
            got: measured.len(),
        });
    }
    if !(block_s > 0.0 && block_s.is_finite()) {
        return Err(DiscrepancyError::InvalidConfig {
            name: "block_s",
            value: block_s,
            reason: "must be > 0",
        });
    }
    let layout = locotouch_tactile::SensorLayout::go1_back();
    if let Some(m) = measured.iter().find(|m| m.bits().len() != layout.len()) {
        return Err(DiscrepancyError::Size {
            what: "measured map",
            expected: layout.len(),
            got: m.bits().len(),
        });
    }
    let t_start = trace.t_s.first().copied().unwrap_or(0.0);
    let (mut fit_frames, mut holdout_frames) = (Vec::new(), Vec::new());
    for (k, t) in trace.t_s.iter().enumerate() {
        if (((t - t_start) / block_s).floor() as i64) % 2 == 0 {
            fit_frames.push(k);
        } else {
            holdout_frames.push(k);
        }
    }
    if fit_frames.is_empty() || holdout_frames.is_empty() {
        return Err(DiscrepancyError::InvalidConfig {
            name: "recording length",
            value: trace.t_s.last().copied().unwrap_or(0.0) - t_start,
            reason: "needs at least two blocks (fit and held out)",
        });
    }
    Ok((fit_frames, holdout_frames))
}

/// Refits the calibration of `base` with `effects` in place: footprint and threshold, or the
/// threshold alone (`DiagnosisConfig::refit_threshold` without `calibrate`).
fn recalibrate(
    base: &mut SensorModel,
    effects: &[SensorEffect],
    nominal: &SensorModel,
    data: &Data,
    config: &DiagnosisConfig,
) -> Result<()> {
    let refit = super::calibrate::fit(
        &base.with_all(effects),
        nominal,
        data.trace,
        data.measured,
        &data.fit_frames,
        &config.calibration,
        config.calibrate,
    )?;
    // Without `calibrate` the footprint stays the baseline's (an effect's footprint is the
    // effect's).
    if config.calibrate {
        base.footprint_x_m = refit.footprint_x_m;
        base.footprint_y_m = refit.footprint_y_m;
    }
    base.threshold_n = refit.threshold_n;
    Ok(())
}

/// Paired held-out gain of `with` over `without` (mean per-frame gap difference) and its
/// standard error.
fn paired_gain(without: &[TaxelMap], with: &[TaxelMap], data: &Data) -> (f64, f64) {
    let a = frame_gaps(without, data.measured, &data.holdout_frames);
    let b = frame_gaps(with, data.measured, &data.holdout_frames);
    let d: Vec<f64> = a.iter().zip(&b).map(|(x, y)| x - y).collect();
    (mean(&d), sd(&d) / (d.len().max(1) as f64).sqrt())
}

/// Diagnoses `measured` maps (one per frame of `trace`) against the `baseline` model.
///
/// With [`DiagnosisConfig::calibrate`] (the default) the baseline's footprint and threshold
/// are first fitted to the recording ([`Diagnosis::calibration`]); `contact_spread` and
/// `threshold_scale` are then part of the calibration, not effects. Pass a model calibrated
/// on a healthy recording of the same skin with `calibrate: false` to judge them as effects.
pub fn diagnose(
    trace: &WorldTrace,
    measured: &[TaxelMap],
    rate_hz: f64,
    baseline: &SensorModel,
    config: &DiagnosisConfig,
) -> Result<Diagnosis> {
    diagnose_with_progress(trace, measured, rate_hz, baseline, config, &|_| {})
}

/// [`diagnose`], calling `progress` as each stage begins (calibration, each step of the
/// search, the timing effects, the final model, the residual): for a progress bar.
pub fn diagnose_with_progress(
    trace: &WorldTrace,
    measured: &[TaxelMap],
    rate_hz: f64,
    baseline: &SensorModel,
    config: &DiagnosisConfig,
    progress: &dyn Fn(Progress),
) -> Result<Diagnosis> {
    // Calibration, the search's steps, the timing effects, the final model, the residual.
    let stages = config.max_effects + 4;
    progress(Progress::new("calibration", 0, stages));
    let (fit_frames, holdout_frames) = split(trace, measured, config.block_s)?;
    let layout = locotouch_tactile::SensorLayout::go1_back();
    let (rows, cols) = (layout.rows, layout.cols);
    let data = Data {
        trace,
        measured,
        fit_frames,
        holdout_frames,
        block_of: super::timing::block_ids(&trace.t_s, config.block_s),
        taxels: rows * cols,
        cols,
    };
    let mut rng = ChaCha8Rng::seed_from_u64(config.seed);
    let nominal = baseline.clone().validated(rows, cols)?;
    let base_maps = render(&nominal, trace)?;
    let gap_nominal = mean(&frame_gaps(&base_maps, measured, &data.holdout_frames));
    // Calibration first: the skin's footprint and threshold.
    // Whether the baseline is refitted at all (fully, or its threshold alone).
    let recalibrates = config.calibrate || config.refit_threshold;
    let mut base_model = if recalibrates {
        let mut m = nominal.clone();
        recalibrate(&mut m, &[], &nominal, &data, config)?;
        m
    } else {
        nominal.clone()
    };
    let mut model = base_model.clone();
    let mut current = render(&model, trace)?;
    // A calibration that makes the held-out gap worse is not one (it absorbed an effect's
    // blur, a latency's say): the search starts from the nominal, and the calibration is
    // refitted after each effect, kept where it lowers the held-out gap.
    let mut calibration_rejected_gap = None;
    if recalibrates {
        let g = mean(&frame_gaps(&current, measured, &data.holdout_frames));
        if g >= gap_nominal {
            calibration_rejected_gap = Some(g);
            base_model = nominal.clone();
            model = base_model.clone();
            current = base_maps.clone();
        }
    }
    let calibrated_maps = current.clone();
    let mut effects: Vec<SensorEffect> = Vec::new();
    let mut steps = Vec::new();
    let mut rejected = Vec::new();
    let library: Vec<EffectKind> = config
        .library
        .iter()
        .copied()
        .filter(|k| {
            !(config.calibrate
                && matches!(k, EffectKind::ContactSpread | EffectKind::ThresholdScale)
                || config.refit_threshold && *k == EffectKind::ThresholdScale)
        })
        .collect();

    // The last step's critical value, for the detection limits.
    let mut last_critical = CHI2_1_P001;
    for step_index in 0..config.max_effects {
        progress(Progress::new(
            "search for an effect",
            1 + step_index,
            stages,
        ));
        let l0 = counts(&current, measured, &data.fit_frames).log_likelihood();
        let floor = noise_floor(&model, &current, &data, config.bootstrap.min(20), &mut rng);
        let gap_now = mean(&frame_gaps(&current, measured, &data.holdout_frames));
        // The current footprint's forces on a timeline, for the timing candidates (the
        // latency grid's 8 frames plus the skew grid's 6.8 over the rows, beyond what the
        // model has).
        let timeline = timeline_of(&model, &data, rows, rate_hz, 8.0 + 0.4 * (rows - 1) as f64)?;
        // Every candidate kind at its best grid value, refined.
        let mut best: Vec<Rendered> = Vec::new();
        let mut all: Vec<(EffectKind, Vec<Rendered>)> = Vec::new();
        for &kind in &library {
            if kind == EffectKind::RandomFlips
                || (kind.continuous() && effects.iter().any(|e| EffectKind::of(e) == kind))
            {
                continue;
            }
            // Candidates render in parallel; each is deterministic, so the thread count
            // changes nothing.
            let grid: Vec<(f64, SensorEffect)> = kind
                .grid(&model, rows, cols, rate_hz)
                .into_iter()
                .filter(|(_, e)| !effects.contains(e))
                .collect();
            let tried = grid
                .par_iter()
                .map(|(value, effect)| {
                    data.rendered(&model, &current, l0, *effect, *value, Some(&timeline))
                })
                .collect::<Result<Vec<_>>>()?;
            all.push((kind, tried));
        }
        // The bootstrap critical value: the family-wise maximum LR over replicates drawn from
        // the current model (grid values only; refinement adds little).
        let critical =
            bootstrap_critical(&model, &current, &data, &all, config.bootstrap, &mut rng);
        last_critical = critical;
        for (kind, mut tried) in all {
            let Some(i) = (0..tried.len()).max_by(|&a, &b| tried[a].lr.total_cmp(&tried[b].lr))
            else {
                continue;
            };
            // The top of a grid is a bound; so is its bottom where the grid spans both sides
            // of the nominal value (a latency at the smallest step is just a small latency).
            let two_sided = matches!(kind, EffectKind::ContactSpread | EffectKind::ThresholdScale);
            let at_bound = kind.continuous() && (i + 1 == tried.len() || (two_sided && i == 0));
            let mut top = tried.swap_remove(i);
            if kind.continuous() && !at_bound {
                top = refine(kind, &model, &current, l0, &data, top, &tried, &timeline)?;
            }
            if at_bound {
                top.value = f64::NAN; // marks "at a bound of its grid"
            }
            best.push(top);
        }
        best.sort_by(|a, b| b.lr.total_cmp(&a.lr));
        rejected.clear();
        let mut accepted = None;
        for cand in best {
            let (gain, se) = paired_gain(&current, &cand.maps, &data);
            let excess = (gap_now - floor.0).max(1e-12);
            let explains = gain / excess;
            let reason = if cand.lr <= critical {
                Some(format!(
                    "likelihood ratio {:.1} below the bootstrap critical value {critical:.1}",
                    cand.lr
                ))
            } else if cand.value.is_nan() {
                Some("best value at a bound of the searched range".to_string())
            } else if gain <= (2.0 * se).max(0.05 * excess) {
                Some(format!(
                    "held-out gain {:.5} not above max(2 SE = {:.5}, 5 % of the excess)",
                    gain,
                    2.0 * se
                ))
            } else {
                None
            };
            match reason {
                None if accepted.is_none() => {
                    accepted = Some((cand, gain));
                }
                None => rejected.push(Rejected {
                    effect: cand.effect,
                    lr: cand.lr,
                    explains,
                    reason: "passed, but a stronger candidate was added first".into(),
                }),
                Some(reason) => rejected.push(Rejected {
                    effect: cand.effect,
                    lr: cand.lr,
                    explains,
                    reason,
                }),
            }
        }
        rejected.truncate(5);
        let Some((cand, _)) = accepted else {
            break;
        };
        let after = mean(&frame_gaps(&cand.maps, measured, &data.holdout_frames));
        steps.push(Step {
            effect: cand.effect,
            lr: cand.lr,
            critical_lr: critical,
            holdout_gap_before: gap_now,
            holdout_gap_after: after,
        });
        effects.push(cand.effect);
        // Joint refinement: every accepted continuous parameter again, with the others in
        // place, so that a parameter error of one effect is not absorbed by the next; then the
        // calibration again with the effects in place.
        // (A skew reads the timeline; the footprint is the one it was made with unless the
        // effect changed it, and then it replays.)
        let with_skew = effects.iter().any(is_skew);
        for i in 0..effects.len() {
            refine_accepted(
                &base_model,
                &mut effects,
                i,
                &data,
                with_skew.then_some(&timeline),
            )?;
        }
        model = base_model.with_all(&effects);
        current = render(&model, trace)?;
        if recalibrates
            && gated_recalibrate(
                &mut base_model,
                &mut current,
                &effects,
                &nominal,
                &data,
                config,
            )?
        {
            model = base_model.with_all(&effects);
        }
        if let Some(last) = steps.last_mut() {
            last.effect = effects[effects.len() - 1];
            last.holdout_gap_after = mean(&frame_gaps(&current, measured, &data.holdout_frames));
        }
    }

    // A latency and a row scan skew both delay the rows where the object lies and fit a
    // contact a few rows wide almost equally well; the greedy search takes whichever scores
    // first, and a skew beside a latency takes part of it. What only one predicts decides:
    // the rows' own delays, flat for a latency, rising with the row for a skew. The found
    // timing effects are replaced by the two hypotheses, each refitted with the others in
    // place; the richer one (latency + skew) is kept only when the held-out rows' delays rise
    // beyond chance, its skew is that slope, it beats the latency alone on the fit half by the
    // chi^2 0.1 % point and it lowers the held-out gap (see `decide_timing`). The other is
    // reported beside.
    let mut row_delay_profile = None;
    let mut alternatives = Vec::new();
    progress(Progress::new(
        "timing effects",
        config.max_effects + 1,
        stages,
    ));
    if library.contains(&EffectKind::RowScanSkew)
        && library.contains(&EffectKind::Latency)
        && effects.iter().any(is_timing)
    {
        let decided = decide_timing(&base_model, &effects, &steps, &data, rows, rate_hz, config)?;
        effects = decided.effects;
        steps = decided.steps;
        model = base_model.with_all(&effects);
        current = decided.maps;
        row_delay_profile = Some(decided.profile);
        alternatives = decided.alternatives;
        // The calibration again with the timing decided (a calibration fitted while a timing
        // effect was missing or wrong absorbed its blur), kept where it lowers the held-out
        // gap.
        if recalibrates
            && gated_recalibrate(
                &mut base_model,
                &mut current,
                &effects,
                &nominal,
                &data,
                config,
            )?
        {
            model = base_model.with_all(&effects);
        }
    }
    progress(Progress::new("final model", config.max_effects + 2, stages));

    // The final model keeps every effect whose held-out paired gain holds in it: each effect
    // is removed in turn (the others and the calibration in place) and kept when the held-out
    // gap rises by more than twice its standard error. The weakest failing one goes first.
    let mut dropped = Vec::new();
    // A skew kept because the held-out rows' own delays rise stays: that slope, which only a
    // skew predicts, is its held-out evidence (the gap gains little from it on a contact a few
    // rows wide). Its removal is not refitted.
    let skew_evidenced = row_delay_profile.as_ref().is_some_and(|p| p.rises(SLOPE_Z));
    loop {
        // Each removal is refitted in parallel; they are compared in effect order.
        let removals = (0..effects.len())
            .into_par_iter()
            .map(|i| {
                if skew_evidenced && is_skew(&effects[i]) {
                    return Ok(None);
                }
                let mut others: Vec<SensorEffect> = effects
                    .iter()
                    .enumerate()
                    .filter(|(j, _)| *j != i)
                    .map(|(_, e)| *e)
                    .collect();
                // The others and the calibration refitted without it (a latency takes back
                // what a skew or a hysteresis had taken; each pass searches +-20 %).
                let mut base = base_model.clone();
                for pass in 0..3 {
                    // A skew among the others reads a timeline of the pass's footprint.
                    let timeline = if others.iter().any(is_skew) {
                        Some(timeline_of(
                            &base.with_all(&others),
                            &data,
                            rows,
                            rate_hz,
                            2.0,
                        )?)
                    } else {
                        None
                    };
                    for j in 0..others.len() {
                        refine_accepted(&base, &mut others, j, &data, timeline.as_ref())?;
                    }
                    if recalibrates && pass < 2 {
                        recalibrate(&mut base, &others, &nominal, &data, config)?;
                    }
                }
                let without = render(&base.with_all(&others), trace)?;
                let (gain, se) = paired_gain(&without, &current, &data);
                Ok(Some((gain, se, others, base)))
            })
            .collect::<Result<Vec<_>>>()?;
        let mut weakest: Option<(usize, f64, f64, Vec<SensorEffect>, SensorModel)> = None;
        for (i, removal) in removals.into_iter().enumerate() {
            let Some((gain, se, others, base)) = removal else {
                continue;
            };
            if gain <= 2.0 * se
                && weakest
                    .as_ref()
                    .is_none_or(|w| gain - 2.0 * se < w.1 - 2.0 * w.2)
            {
                weakest = Some((i, gain, se, others, base));
            }
        }
        let Some((i, gain, se, others, base)) = weakest else {
            break;
        };
        base_model = base;
        // `steps` and `effects` are parallel lists (one step per accepted effect).
        effects = others;
        let st = steps.remove(i);
        dropped.push((
            st,
            format!(
                "its held-out gain in the final model, {gain:.5}, is not above 2 SE = {:.5}",
                2.0 * se
            ),
        ));
        for (st, e) in steps.iter_mut().zip(&effects) {
            st.effect = *e;
        }
        model = base_model.with_all(&effects);
        current = render(&model, trace)?;
    }

    // An alternative to effects the final model no longer has (a skew dropped as it did not
    // hold) is no longer one.
    alternatives.retain(|a| {
        a.instead_of.iter().all(|x| {
            effects
                .iter()
                .any(|e| EffectKind::of(e) == EffectKind::of(x))
        })
    });
    // Against a reference, a threshold refitted far from the reference's may be a wider (or
    // narrower) contact in disguise: the ridge between them is measured, and the two are
    // named apart where the held-out data can tell them apart, reported together where not.
    let mut confounded = Vec::new();
    if config.refit_threshold
        && !config.calibrate
        && library.contains(&EffectKind::ContactSpread)
        && !effects
            .iter()
            .any(|e| matches!(e, SensorEffect::ContactSpread { .. }))
    {
        match threshold_or_spread(&base_model, &effects, &nominal, &current, &data, config)? {
            Some(ThresholdOrSpread::Spread {
                effect,
                threshold_n,
                maps,
            }) => {
                let before = mean(&frame_gaps(&current, measured, &data.holdout_frames));
                base_model.threshold_n = threshold_n;
                effects.push(effect);
                model = base_model.with_all(&effects);
                let l_before = counts(&current, measured, &data.fit_frames).log_likelihood();
                let l_after = counts(&maps, measured, &data.fit_frames).log_likelihood();
                steps.push(Step {
                    effect,
                    lr: 2.0 * (l_after - l_before),
                    critical_lr: CHI2_1_P001,
                    holdout_gap_before: before,
                    holdout_gap_after: mean(&frame_gaps(&maps, measured, &data.holdout_frames)),
                });
                current = maps;
            }
            Some(ThresholdOrSpread::Confounded(c)) => confounded.push(c),
            None => {}
        }
    }
    progress(Progress::new("residual", config.max_effects + 3, stages));
    // What is left: a flip rate, structure, a model-form floor, or nothing. The contact's
    // edge (where a contact model of another form disagrees) is judged apart: its excess over
    // the flips is the model-form floor; the readings away from it decide whether structure
    // remains.
    let mut floor = noise_floor(&model, &current, &data, config.bootstrap.min(30), &mut rng);
    let mut residual_after = data.residual(&current, &data.holdout_frames, rate_hz, &model);
    let mut gap_after_now = mean(&frame_gaps(&current, measured, &data.holdout_frames));
    let off = &residual_after;
    let off_se = (model.flip_rate.max(1e-6) / off.off_edge_readings.max(1.0)).sqrt();
    let off_excess = off.off_edge_rate - model.flip_rate;
    let off_significant = off_excess > 4.0 * off_se && off_excess > 0.1 * model.flip_rate;
    let structured =
        off.taxel_dispersion_z > config.structure_z || off.persistence_z > config.structure_z;
    // Edge disagreement that grows with the object's speed is a timing effect, not the
    // contact's form.
    let speed_dependent = off.edge_rate_fast > 2.0 * off.edge_rate_slow + 0.02;
    let mut unexplained = false;
    if off_significant && !structured {
        if library.contains(&EffectKind::RandomFlips) {
            // Unstructured excess: the flip rate, estimated away from the contact's edge on
            // the fit half's live taxels.
            let renderer = SensorRenderer::new(model.clone())?;
            let mut edge = vec![false; data.taxels];
            let (mut flips, mut live) = (0usize, 0usize);
            for &k in &data.fit_frames {
                contact_edges(current[k].bits(), rows, cols, &mut edge);
                for (t, (a, b)) in current[k].bits().iter().zip(measured[k].bits()).enumerate() {
                    if !renderer.is_dead(t) && !edge[t] {
                        live += 1;
                        flips += usize::from(a != b);
                    }
                }
            }
            let rate = flips as f64 / live.max(1) as f64;
            let effect = SensorEffect::RandomFlips { rate };
            let before = gap_after_now;
            model = model.with(&effect);
            effects.push(effect);
            floor = noise_floor(&model, &current, &data, config.bootstrap.min(30), &mut rng);
            steps.push(Step {
                effect,
                lr: f64::NAN,
                critical_lr: f64::NAN,
                holdout_gap_before: before,
                holdout_gap_after: before,
            });
            residual_after = data.residual(&current, &data.holdout_frames, rate_hz, &model);
        } else {
            unexplained = true;
        }
    } else if (off_significant && structured) || speed_dependent {
        unexplained = true;
    }
    gap_after_now = mean(&frame_gaps(&current, measured, &data.holdout_frames));
    let model_form_floor = if unexplained && speed_dependent {
        0.0
    } else {
        residual_after.edge_excess
    };
    // With structure left unexplained, an effect that removed less than half of the excess
    // present when it was added is a partial match: kept in the model (its held-out gain
    // holds), but not claimed as the explanation.
    let partial: Vec<Step> = if unexplained {
        steps
            .iter()
            .filter(|st| {
                let excess = st.holdout_gap_before - floor.0 - model_form_floor;
                let explained_half =
                    excess > 0.0 && (st.holdout_gap_before - st.holdout_gap_after) >= 0.5 * excess;
                !(st.lr.is_nan() || explained_half)
            })
            .cloned()
            .collect()
    } else {
        Vec::new()
    };
    let gap_before = gap_nominal;
    let residual_before = data.residual(&base_maps, &data.holdout_frames, rate_hz, &nominal);
    let calibration = recalibrates.then(|| {
        let mut cal_model = base_model.clone();
        cal_model.flip_rate = nominal.flip_rate;
        let gap_cal = mean(&frame_gaps(
            &calibrated_maps,
            measured,
            &data.holdout_frames,
        ));
        let mut c = super::calibrate::report(
            cal_model,
            &nominal,
            gap_nominal,
            gap_cal,
            &config.calibration,
        );
        c.rejected_gap = calibration_rejected_gap;
        c
    });
    let detection_limits = detection_limits(
        &model,
        &current,
        &effects,
        &library,
        &data,
        rows,
        rate_hz,
        last_critical,
        row_delay_profile.as_ref(),
    )?;
    let verdict = verdict_text(
        &effects,
        gap_before,
        gap_after_now,
        floor,
        model_form_floor,
        unexplained,
        &rejected,
        &partial,
        &residual_after,
        calibration.as_ref(),
        &alternatives,
        row_delay_profile.as_ref(),
        &confounded,
        &detection_limits,
    );
    Ok(Diagnosis {
        gap_before,
        gap_after: gap_after_now,
        noise_floor: floor.0,
        noise_floor_sd: floor.1,
        model_form_floor,
        effects,
        unexplained,
        steps,
        rejected,
        partial,
        dropped: dropped
            .into_iter()
            .map(|(step, reason)| Dropped { step, reason })
            .collect(),
        alternatives,
        row_delay_profile,
        confounded,
        detection_limits,
        residual_after,
        residual_before,
        calibration,
        model,
        verdict,
    })
}

/// Per kind of `library` not among `effects`, the smallest effect the recording could have
/// shown beside `model` (whose maps are `current`), against the sensor's noise alone.
///
/// A recording made by `model` with the effect (`truth`) reads each reading as `truth` says
/// with probability 1 - p (p the flip rate). A candidate of the search differs from `current`
/// in some readings; where `truth` agrees with the candidate, the expected fit-half likelihood
/// ratio gains 2 (1 - 2p) ln((1 - p) / p), where it agrees with `current` it loses as much, and
/// the held-out gain per frame moves by (1 - 2p) / taxels (with the flips' binomial noise). The
/// candidates are those the search would try: its grid values, and the truth's own value
/// where the grid's best is not its first (the search refines only between grid neighbours).
/// An effect shows when the best candidate's ratio exceeds `critical` (the last step's
/// bootstrap value) and its gain twice its standard error. A row scan skew's limit is at least
/// what the rows' delay `profile` (when a timing effect was found) lets a skew be told from a
/// latency by; without one, the search's alone.
#[allow(clippy::too_many_arguments)] // one call site; the diagnosis's state
fn detection_limits(
    model: &SensorModel,
    current: &[TaxelMap],
    effects: &[SensorEffect],
    library: &[EffectKind],
    data: &Data,
    rows: usize,
    rate_hz: f64,
    critical: f64,
    profile: Option<&RowDelayProfile>,
) -> Result<Vec<SensorDetectionLimit>> {
    let p = model.flip_rate.clamp(1e-4, 0.49);
    let w = 1.0 - 2.0 * p;
    let per_reading_lr = 2.0 * w * ((1.0 - p) / p).ln();
    let taxels = data.taxels as f64;
    // (net agreement with the candidate over `current`, readings the candidate changes) of
    // frame k.
    let tally = |k: usize, cand: &[TaxelMap], truth: &[TaxelMap]| -> (f64, f64) {
        let (mut net, mut changed) = (0i64, 0i64);
        for ((c, cur), t) in cand[k]
            .bits()
            .iter()
            .zip(current[k].bits())
            .zip(truth[k].bits())
        {
            if c != cur {
                changed += 1;
                net += if t == c { 1 } else { -1 };
            }
        }
        (net as f64, changed as f64)
    };
    // (expected LR, whether the candidate passes both gates) against a recording of `truth`.
    let judge = |cand: &[TaxelMap], truth: &[TaxelMap]| -> (f64, bool) {
        let net_fit: f64 = data
            .fit_frames
            .iter()
            .map(|&k| tally(k, cand, truth).0)
            .sum();
        let lr = per_reading_lr * net_fit;
        let (gains, changed): (Vec<f64>, Vec<f64>) = data
            .holdout_frames
            .iter()
            .map(|&k| {
                let (net, ch) = tally(k, cand, truth);
                (w * net / taxels, ch / taxels)
            })
            .unzip();
        let n = gains.len().max(1) as f64;
        let var = sd(&gains).powi(2) + 4.0 * p * (1.0 - p) * mean(&changed) / taxels;
        (lr, lr > critical && mean(&gains) > 2.0 * (var / n).sqrt())
    };
    let l0 = counts(current, data.measured, &data.fit_frames).log_likelihood();
    let named = |k: EffectKind| effects.iter().any(|e| EffectKind::of(e) == k);
    let mut timeline = None;
    let mut out = Vec::new();
    for &kind in library {
        match kind {
            EffectKind::RandomFlips => continue,
            EffectKind::DeadRow | EffectKind::DeadColumn => {
                // The search tries every line: a dead line shows when its own candidate passes.
                let mut lines = Vec::new();
                for (x, e) in kind.grid(model, rows, data.cols, rate_hz) {
                    if effects.contains(&e) {
                        continue;
                    }
                    let r = data.rendered(model, current, l0, e, x, None)?;
                    if judge(&r.maps, &r.maps).1 {
                        lines.push(x as usize);
                    }
                }
                lines.sort_unstable();
                out.push(SensorDetectionLimit {
                    kind,
                    smallest: None,
                    largest_tried: None,
                    lines,
                });
                continue;
            }
            _ if named(kind) => continue,
            _ => {}
        }
        if is_timing_kind(kind) && timeline.is_none() {
            timeline = Some(timeline_of(
                model,
                data,
                rows,
                rate_hz,
                8.0 + 0.4 * rows.saturating_sub(1) as f64,
            )?);
        }
        let tl = timeline.as_ref();
        let grid = kind.grid(model, rows, data.cols, rate_hz);
        // One side of the model's value, or both (a spread or threshold scale widens or
        // narrows): each searched from the model's value outwards.
        let two_sided = matches!(kind, EffectKind::ContactSpread | EffectKind::ThresholdScale);
        let sides: Vec<Vec<(f64, SensorEffect)>> = if two_sided {
            let mut below: Vec<_> = grid.iter().filter(|(x, _)| *x < 1.0).copied().collect();
            below.reverse();
            let above: Vec<_> = grid.iter().filter(|(x, _)| *x > 1.0).copied().collect();
            vec![below, above]
        } else {
            vec![grid]
        };
        let neutral = if two_sided { 1.0 } else { 0.0 };
        for side in sides {
            let Some(&(_, largest)) = side.last() else {
                continue;
            };
            // The side's grid renders, in order, as far as needed.
            let mut renders: Vec<Vec<TaxelMap>> = Vec::new();
            let mut smallest = None;
            for (i, &(x, e)) in side.iter().enumerate() {
                renders.push(data.rendered(model, current, l0, e, x, tl)?.maps);
                if !judge(&renders[i], &renders[i]).1 {
                    continue;
                }
                // Between the last grid value that did not show (or none at all) and this
                // one, four halvings; the truth there judged by the candidates the search
                // would have.
                let mut lo = i.checked_sub(1).map_or(neutral, |j| side[j].0);
                let (mut hi, mut best) = (x, e);
                if let Some(&(xn, next)) = side.get(i + 1) {
                    renders.push(data.rendered(model, current, l0, next, xn, tl)?.maps);
                }
                for _ in 0..4 {
                    let mid = 0.5 * (lo + hi);
                    let Some(m) = kind.at(mid, model) else {
                        lo = mid;
                        continue;
                    };
                    let truth = data.rendered(model, current, l0, m, mid, tl)?.maps;
                    let (best_grid, (_, grid_passes)) = renders
                        .iter()
                        .map(|c| judge(c, &truth))
                        .enumerate()
                        .max_by(|a, b| a.1.0.total_cmp(&b.1.0))
                        .unwrap_or((0, (f64::NEG_INFINITY, false)));
                    let refined_passes = best_grid > 0 && judge(&truth, &truth).1;
                    if grid_passes || refined_passes {
                        (hi, best) = (mid, m);
                    } else {
                        lo = mid;
                    }
                }
                // A skew beside a latency is kept only when the held-out rows' delays rise
                // by SLOPE_Z standard errors: that is its limit where it is larger.
                if let (SensorEffect::RowScanSkew { seconds_per_row }, Some(p)) = (best, profile) {
                    let by_profile = SLOPE_Z * p.slope_se_s_per_row;
                    if by_profile > seconds_per_row {
                        best = SensorEffect::RowScanSkew {
                            seconds_per_row: by_profile,
                        };
                    }
                }
                smallest = Some(best);
                break;
            }
            out.push(SensorDetectionLimit {
                kind,
                smallest,
                largest_tried: Some(largest),
                lines: Vec::new(),
            });
        }
    }
    Ok(out)
}

/// Whether a kind is a timing effect's (latency or row scan skew).
fn is_timing_kind(k: EffectKind) -> bool {
    matches!(k, EffectKind::Latency | EffectKind::RowScanSkew)
}

/// How many standard errors the held-out rows' delay slope must rise for a row scan skew to
/// be kept beside a latency (the slope's block-bootstrap error). On the independent skins'
/// recordings without a skew the slope stayed within 2.1 of them (a misfit contact leaves a
/// small row-to-row bias).
const SLOPE_Z: f64 = 3.0;

/// Whether an effect is a row scan skew.
fn is_skew(e: &SensorEffect) -> bool {
    matches!(e, SensorEffect::RowScanSkew { .. })
}

/// A force timeline of `model`'s footprint over the recording, reaching back 1.6 times the
/// model's own delay at the last row plus `extra_frames` (a whole number of frames, so that
/// frames fall on its nodes).
fn timeline_of(
    model: &SensorModel,
    data: &Data,
    rows: usize,
    rate_hz: f64,
    extra_frames: f64,
) -> Result<ForceTimeline> {
    let frame = 1.0 / rate_hz;
    let own = model.latency_s + model.row_scan_skew_s_per_row * rows.saturating_sub(1) as f64;
    let lead = ((1.6 * own / frame + extra_frames + 1.0).ceil()) * frame;
    SensorRenderer::new(model.clone())?.timeline(data.trace, lead, TIMELINE_STEP_FRAMES * frame)
}

/// Whether an effect is a timing effect (latency or row scan skew).
fn is_timing(e: &SensorEffect) -> bool {
    is_timing_kind(EffectKind::of(e))
}

/// The timing effects decided: the effects with them in place, the steps parallel to them,
/// the exact maps, the rows' delay profile and the alternative not taken.
struct TimingDecision {
    effects: Vec<SensorEffect>,
    steps: Vec<Step>,
    maps: Vec<TaxelMap>,
    profile: RowDelayProfile,
    alternatives: Vec<Alternative>,
}

/// Replaces the timing effects among `effects` by a latency alone or a latency with a row
/// scan skew, whichever the recording supports (see the call site), each refitted jointly
/// with the other effects on a force timeline and judged on exact renders.
fn decide_timing(
    base: &SensorModel,
    effects: &[SensorEffect],
    steps: &[Step],
    data: &Data,
    rows: usize,
    rate_hz: f64,
    config: &DiagnosisConfig,
) -> Result<TimingDecision> {
    let frame = 1.0 / rate_hz;
    let (mut rest, mut rest_steps) = (Vec::new(), Vec::new());
    let (mut found_lat, mut found_skew, mut critical) = (None, None, CHI2_1_P001);
    for (e, st) in effects.iter().zip(steps) {
        match *e {
            SensorEffect::Latency { seconds } => found_lat = Some(seconds),
            SensorEffect::RowScanSkew { seconds_per_row } => found_skew = Some(seconds_per_row),
            _ => {
                rest.push(*e);
                rest_steps.push(st.clone());
                continue;
            }
        }
        if st.critical_lr.is_finite() {
            critical = critical.max(st.critical_lr);
        }
    }
    let last_row = rows.saturating_sub(1) as f64;
    let found_max = base.latency_s
        + found_lat.unwrap_or(0.0)
        + (base.row_scan_skew_s_per_row + found_skew.unwrap_or(0.0)) * last_row;
    // The delays tried per row: up to the latency grid's top (8 frames) or 1.5 times the found
    // delay of the last row, in quarter frames.
    let max_delay = (8.0 * frame).max(1.5 * found_max);
    // The refits scale each parameter by at most 1.25 a pass, two passes: the timeline reaches
    // that far back (a whole number of frames, so that frames fall on its nodes).
    let lead = ((1.6 * max_delay + frame) / frame).ceil() * frame;
    let plain = base.with_all(&rest);
    let timeline = SensorRenderer::new(plain.clone())?.timeline(
        data.trace,
        lead,
        TIMELINE_STEP_FRAMES * frame,
    )?;
    // The rows' delays on the fit half give the hypotheses' starting values; on the held-out
    // half they are the test (a skew must show its slope on data it was not fitted to).
    let profile_on = |frames: &[usize]| {
        row_delay_profile(
            &plain,
            &timeline,
            data.trace,
            data.measured,
            frames,
            &data.block_of,
            max_delay,
            0.25 * frame,
            200,
            config.seed,
        )
    };
    let (profile, held_out_profile) = (
        profile_on(&data.fit_frames)?,
        profile_on(&data.holdout_frames)?,
    );
    let fit_ll = |m: &[TaxelMap]| counts(m, data.measured, &data.fit_frames).log_likelihood();
    let with_timing = |lat: f64, skew: Option<f64>| -> Vec<SensorEffect> {
        let mut e = rest.clone();
        e.push(SensorEffect::Latency {
            seconds: lat.max(1e-4),
        });
        if let Some(s) = skew {
            e.push(SensorEffect::RowScanSkew {
                seconds_per_row: s.max(0.02 * frame),
            });
        }
        e
    };
    // Starts: the profile's, and the greedy search's own where it had that hypothesis.
    // The mean of the informative rows (0-based).
    let used: Vec<f64> = (0..profile.delay_s.len())
        .filter(|&r| profile.delay_s[r].is_some())
        .map(|r| r as f64)
        .collect();
    let mean_row = mean(&used);
    // The profile's delays are whole (the baseline's own delay, a reference's, included);
    // the hypotheses add to the baseline's.
    let (own_lat, own_skew) = (plain.latency_s, plain.row_scan_skew_s_per_row);
    let mut lat_starts = vec![profile.common_delay_s - own_lat];
    let mut pair_starts = vec![(
        profile.intercept_s - own_lat,
        profile.slope_s_per_row - own_skew,
    )];
    match (found_lat, found_skew) {
        (Some(l), None) => {
            lat_starts.push(l);
            // The found latency with a small skew, besides the profile's line.
            pair_starts.push((l, 0.05 * frame));
        }
        (l, Some(s)) => {
            pair_starts.push((l.unwrap_or(0.0), s));
            lat_starts.push(l.unwrap_or(0.0) + s * mean_row);
        }
        (None, None) => {}
    }
    let trials: Vec<(bool, Vec<SensorEffect>)> = lat_starts
        .iter()
        .map(|&l| (false, with_timing(l, None)))
        .chain(
            pair_starts
                .iter()
                .map(|&(l, s)| (true, with_timing(l, Some(s)))),
        )
        .collect();
    let refitted = trials
        .into_par_iter()
        .map(|(pair, mut trial)| {
            for _ in 0..2 {
                for j in 0..trial.len() {
                    refine_accepted(base, &mut trial, j, data, Some(&timeline))?;
                }
            }
            let maps = SensorRenderer::new(base.with_all(&trial))?
                .render_noise_free_with(data.trace, &timeline)?;
            Ok((pair, fit_ll(&maps), trial))
        })
        .collect::<Result<Vec<_>>>()?;
    let best_of = |pair: bool| {
        refitted
            .iter()
            .filter(|r| r.0 == pair)
            .max_by(|a, b| a.1.total_cmp(&b.1))
            .map(|r| r.2.clone())
            .unwrap_or_else(|| with_timing(profile.common_delay_s, pair.then_some(0.0)))
    };
    let (lat_effects, pair_effects) = (best_of(false), best_of(true));
    // Exact renders decide.
    let (maps_plain, maps_lat, maps_pair) = (
        render(&plain, data.trace)?,
        render(&base.with_all(&lat_effects), data.trace)?,
        render(&base.with_all(&pair_effects), data.trace)?,
    );
    let (l_plain, l_lat, l_pair) = (fit_ll(&maps_plain), fit_ll(&maps_lat), fit_ll(&maps_pair));
    let gaps = |m: &[TaxelMap]| frame_gaps(m, data.measured, &data.holdout_frames);
    let (g_plain, g_lat, g_pair) = (gaps(&maps_plain), gaps(&maps_lat), gaps(&maps_pair));
    let blocks: Vec<usize> = data
        .holdout_frames
        .iter()
        .map(|&k| data.block_of[k])
        .collect();
    let gain = bootstrap_gain(&g_lat, &g_pair, &blocks, 1000, config.seed);
    let lr_pair = 2.0 * (l_pair - l_lat);
    let rises = held_out_profile.rises(SLOPE_Z);
    // The pair's own skew must be one the held-out rows' delays show: above what the slope's
    // error lets pass as chance, and within 3 errors of the slope (a pair that fits its skew
    // for another reason, a skin's own lag that differs between loading and unloading say,
    // is not a skew).
    let pair_skew = pair_effects.iter().find_map(|e| match e {
        SensorEffect::RowScanSkew { seconds_per_row } => Some(*seconds_per_row),
        _ => None,
    });
    let se = held_out_profile.slope_se_s_per_row;
    let consistent = pair_skew.is_some_and(|s| {
        s > SLOPE_Z * se && (s - held_out_profile.slope_s_per_row).abs() <= 3.0 * se
    });
    let pair_wins = rises && consistent && lr_pair > CHI2_1_P001 && gain.mean > 0.0;
    let profile = held_out_profile;
    let ms = |x: f64| 1e3 * x;
    let timing_of = |e: &[SensorEffect]| -> Vec<SensorEffect> {
        e.iter().filter(|x| is_timing(x)).copied().collect()
    };
    let (lat_t, pair_t) = (timing_of(&lat_effects), timing_of(&pair_effects));
    let mut steps_out = rest_steps;
    steps_out.push(Step {
        effect: lat_effects[lat_effects.len() - 1],
        lr: 2.0 * (l_lat - l_plain),
        critical_lr: critical,
        holdout_gap_before: mean(&g_plain),
        holdout_gap_after: mean(&g_lat),
    });
    let alternative = if pair_wins {
        // The pair's latency is its own (refitted with the skew).
        let n = steps_out.len();
        steps_out[n - 1].effect = pair_effects[pair_effects.len() - 2];
        steps_out.push(Step {
            effect: pair_effects[pair_effects.len() - 1],
            lr: lr_pair,
            critical_lr: CHI2_1_P001,
            holdout_gap_before: mean(&g_lat),
            holdout_gap_after: mean(&g_pair),
        });
        Alternative {
            effects: lat_t,
            instead_of: pair_t,
            holdout_gap: mean(&g_lat),
            named_holdout_gap: mean(&g_pair),
            named_gain: gain,
            reason: format!(
                "the held-out rows' own delays rise by {:.2} +- {:.2} ms per row (z {:.1} > {SLOPE_Z}), which only a skew predicts; the pair's held-out gain over the latency alone is {:.4} % (block bootstrap, 90 %: {:.4} .. {:.4} %)",
                ms(profile.slope_s_per_row),
                ms(profile.slope_se_s_per_row),
                profile.slope_z(),
                100.0 * gain.mean,
                100.0 * gain.low,
                100.0 * gain.high
            ),
        }
    } else {
        let reason = if !rises {
            format!(
                "the held-out rows' own delays do not rise with the row ({:+.2} +- {:.2} ms per row over {} rows; a skew's signature is a slope, a latency's a flat line; a skew above {:.2} ms/row would show), so the simpler latency is kept",
                ms(profile.slope_s_per_row),
                ms(profile.slope_se_s_per_row),
                profile.rows_used,
                ms(SLOPE_Z * profile.slope_se_s_per_row)
            )
        } else if !consistent {
            format!(
                "its fitted skew, {:.2} ms/row, is not the slope the held-out rows' delays show ({:+.2} +- {:.2} ms per row)",
                ms(pair_skew.unwrap_or(0.0)),
                ms(profile.slope_s_per_row),
                ms(profile.slope_se_s_per_row)
            )
        } else if lr_pair <= CHI2_1_P001 {
            format!(
                "it fits the fit half no better than the latency alone (likelihood ratio {lr_pair:.1} <= {CHI2_1_P001})"
            )
        } else {
            format!(
                "it does not lower the held-out gap: gain over the latency alone {:.4} % (block bootstrap, 90 %: {:.4} .. {:.4} %)",
                100.0 * gain.mean,
                100.0 * gain.low,
                100.0 * gain.high
            )
        };
        Alternative {
            effects: pair_t,
            instead_of: lat_t,
            holdout_gap: mean(&g_pair),
            named_holdout_gap: mean(&g_lat),
            named_gain: GainInterval {
                mean: -gain.mean,
                low: -gain.high,
                high: -gain.low,
            },
            reason,
        }
    };
    let (effects_out, maps) = if pair_wins {
        (pair_effects, maps_pair)
    } else {
        (lat_effects, maps_lat)
    };
    Ok(TimingDecision {
        effects: effects_out,
        steps: steps_out,
        maps,
        profile,
        alternatives: vec![alternative],
    })
}

/// Refits the calibration of `base` with `effects` in place and keeps it, with its exact maps
/// in `current` (the maps of `base` with `effects`), when it lowers the held-out gap; true when
/// it did.
fn gated_recalibrate(
    base: &mut SensorModel,
    current: &mut Vec<TaxelMap>,
    effects: &[SensorEffect],
    nominal: &SensorModel,
    data: &Data,
    config: &DiagnosisConfig,
) -> Result<bool> {
    let mut b = base.clone();
    recalibrate(&mut b, effects, nominal, data, config)?;
    if b == *base {
        return Ok(false);
    }
    let maps = render(&b.with_all(effects), data.trace)?;
    let gap = |m: &[TaxelMap]| mean(&frame_gaps(m, data.measured, &data.holdout_frames));
    if gap(&maps) >= gap(current) {
        return Ok(false);
    }
    *base = b;
    *current = maps;
    Ok(true)
}

/// What [`threshold_or_spread`] found.
enum ThresholdOrSpread {
    /// The spread explains the recording better than the refitted threshold: the effect, the
    /// threshold with it (the reference's, or refitted beside the spread) and the maps.
    Spread {
        effect: SensorEffect,
        threshold_n: f64,
        maps: Vec<TaxelMap>,
    },
    /// Both fit alike.
    Confounded(Confounded),
}

/// Against a reference (`refit_threshold` without `calibrate`): when the refitted threshold
/// of `base` is outside the nominal band of the reference's (`nominal`), the footprint is
/// scanned from the reference's (1 to 3 times) towards the side that widens (a lower threshold) or narrows
/// (a higher one) the footprint, the threshold profiled at each; the held-out gaps along that
/// ridge say whether the threshold alone, the spread (at the reference's threshold, or with
/// both moved where the threshold alone falls short), or both alike explain the recording.
fn threshold_or_spread(
    base: &SensorModel,
    effects: &[SensorEffect],
    nominal: &SensorModel,
    current: &[TaxelMap],
    data: &Data,
    config: &DiagnosisConfig,
) -> Result<Option<ThresholdOrSpread>> {
    let th_scale = base.threshold_n / nominal.threshold_n.max(1e-12);
    let [lo, hi] = config.calibration.nominal_band;
    if (lo..=hi).contains(&th_scale) || !th_scale.is_finite() {
        return Ok(None);
    }
    let widen = th_scale < 1.0;
    // Up to 3 times (a threshold at a twentieth of the reference's can stand for a footprint
    // twice as wide), finely near the reference's.
    let scales: Vec<f64> = (0..=16)
        .map(|k| 0.05 * f64::from(k))
        .chain((1..=12).map(|k| 0.8 + 0.1 * f64::from(k)))
        .map(|step| {
            if widen {
                1.0 + step
            } else {
                1.0 / (1.0 + step)
            }
        })
        .collect();
    // Thresholds from the refitted one to the reference's (and a little beyond each).
    let (t_a, t_b) = (
        base.threshold_n.min(nominal.threshold_n) / 1.3,
        base.threshold_n.max(nominal.threshold_n) * 1.3,
    );
    let thresholds: Vec<f64> = (0..=32)
        .map(|i| t_a * (t_b / t_a).powf(f64::from(i) / 32.0))
        .chain([base.threshold_n, nominal.threshold_n])
        .collect();
    let gaps = |m: &[TaxelMap]| frame_gaps(m, data.measured, &data.holdout_frames);
    // Per footprint scale: the profiled threshold's maps, and the maps at the reference's.
    let points = scales
        .par_iter()
        .map(|&s| {
            let mut m = base.with_all(effects);
            m.footprint_x_m = nominal.footprint_x_m * s;
            m.footprint_y_m = nominal.footprint_y_m * s;
            let mut renderer = SensorRenderer::new(m)?;
            let forces = renderer.render_forces(data.trace)?;
            let mut best: Option<(f64, f64, Vec<TaxelMap>)> = None;
            for &th in &thresholds {
                let maps = renderer.maps_from_forces(&forces, th)?;
                let l = counts(&maps, data.measured, &data.fit_frames).log_likelihood();
                if best.as_ref().is_none_or(|b| l > b.1) {
                    best = Some((th, l, maps));
                }
            }
            let pinned = renderer.maps_from_forces(&forces, nominal.threshold_n)?;
            Ok((s, best, pinned))
        })
        .collect::<Result<Vec<_>>>()?;
    // (footprint scale, threshold, held-out gaps, maps) of every profiled and pinned point.
    let mut all: Vec<(f64, f64, Vec<f64>, Vec<TaxelMap>)> = Vec::new();
    for (s, best, pinned) in points {
        if let Some((th, _, maps)) = best {
            all.push((s, th, gaps(&maps), maps));
        }
        all.push((s, nominal.threshold_n, gaps(&pinned), pinned));
    }
    let blocks: Vec<usize> = data
        .holdout_frames
        .iter()
        .map(|&k| data.block_of[k])
        .collect();
    let g_current = gaps(current);
    let Some(best_i) = (0..all.len()).min_by(|&a, &b| mean(&all[a].2).total_cmp(&mean(&all[b].2)))
    else {
        return Ok(None);
    };
    // A point fits alike when the best's held-out gain over it is not supported.
    let alike =
        |g: &[f64]| bootstrap_gain(g, &all[best_i].2, &blocks, 1000, config.seed).low <= 0.0;
    let pinned: Vec<usize> = (0..all.len())
        .filter(|&i| all[i].1 == nominal.threshold_n && all[i].0 != 1.0)
        .collect();
    let Some(spread_i) = pinned
        .iter()
        .copied()
        .min_by(|&a, &b| mean(&all[a].2).total_cmp(&mean(&all[b].2)))
    else {
        return Ok(None);
    };
    let (threshold_alike, spread_alike) = (alike(&g_current), alike(&all[spread_i].2));
    let spread_of = |s: f64| SensorEffect::ContactSpread {
        footprint_x_m: nominal.footprint_x_m * s,
        footprint_y_m: nominal.footprint_y_m * s,
    };
    let spread_effect = spread_of(all[spread_i].0);
    if !threshold_alike {
        // The threshold alone falls short of the ridge's best: the footprint changed. At the
        // reference's threshold where that fits alike, else with the best point's threshold
        // (both moved).
        let i = if spread_alike { spread_i } else { best_i };
        if all[i].0 == 1.0 {
            return Ok(None);
        }
        let (s, th, _, maps) = all.swap_remove(i);
        return Ok(Some(ThresholdOrSpread::Spread {
            effect: spread_of(s),
            threshold_n: th,
            maps,
        }));
    }
    if !spread_alike {
        return Ok(None);
    }
    let ridge: Vec<[f64; 3]> = all
        .iter()
        .filter(|p| alike(&p.2))
        .map(|p| [p.0, p.1 / nominal.threshold_n, mean(&p.2)])
        .collect();
    let (s_lo, s_hi) = ridge.iter().fold((f64::INFINITY, 0.0f64), |a, p| {
        (a.0.min(p[0]), a.1.max(p[0]))
    });
    let (t_lo, t_hi) = ridge.iter().fold((f64::INFINITY, 0.0f64), |a, p| {
        (a.0.min(p[1]), a.1.max(p[1]))
    });
    Ok(Some(ThresholdOrSpread::Confounded(Confounded {
        effects: vec![
            SensorEffect::ThresholdScale { factor: th_scale },
            spread_effect,
        ],
        reason: format!(
            "a threshold {th_scale:.2} x the reference's with its footprint, or its threshold with a footprint {:.2} x: held-out {:.2} % and {:.2} %; footprints {s_lo:.2}-{s_hi:.2} x with thresholds {t_lo:.2}-{t_hi:.2} x fit alike; a recording with a lighter or heavier object tells them apart (a threshold acts in proportion to the load, a spread does not)",
            all[spread_i].0,
            100.0 * mean(&g_current),
            100.0 * mean(&all[spread_i].2),
        ),
        ridge,
    })))
}

/// Mean and standard deviation of the held-out gap that `model`'s flips alone give.
fn noise_floor(
    model: &SensorModel,
    current: &[TaxelMap],
    data: &Data,
    replicates: usize,
    rng: &mut ChaCha8Rng,
) -> (f64, f64) {
    let Ok(renderer) = SensorRenderer::new(model.clone()) else {
        return (model.flip_rate, 0.0);
    };
    let p = model.flip_rate;
    let n_frames = data.holdout_frames.len().max(1) as f64;
    let gaps: Vec<f64> = (0..replicates.max(2))
        .map(|_| {
            let mut flips = 0usize;
            for _ in &data.holdout_frames {
                for t in 0..data.taxels {
                    if rng.random::<f64>() < p && !renderer.is_dead(t) {
                        flips += 1;
                    }
                }
            }
            flips as f64 / (n_frames * data.taxels as f64)
        })
        .collect();
    let _ = current;
    (mean(&gaps), sd(&gaps))
}

/// The family-wise maximum likelihood ratio over replicates of the current model.
fn bootstrap_critical(
    model: &SensorModel,
    current: &[TaxelMap],
    data: &Data,
    candidates: &[(EffectKind, Vec<Rendered>)],
    replicates: usize,
    rng: &mut ChaCha8Rng,
) -> f64 {
    let Ok(renderer) = SensorRenderer::new(model.clone()) else {
        return f64::INFINITY;
    };
    let p = model.flip_rate;
    let frames = &data.fit_frames;
    let mut flipped = vec![vec![false; data.taxels]; current.len()];
    let mut worst = Vec::with_capacity(replicates);
    for _ in 0..replicates {
        // Replicate: the current model's noise-free maps with fresh flips.
        let mut base = Agreement::default();
        for &k in frames {
            for (t, slot) in flipped[k].iter_mut().enumerate() {
                let f = rng.random::<f64>() < p && !renderer.is_dead(t);
                *slot = f;
                let s = current[k].bits()[t];
                base.count(s, s != f);
            }
        }
        let l0 = base.log_likelihood();
        let mut max_lr: f64 = 0.0;
        for (_, tried) in candidates {
            for r in tried {
                let mut a = base;
                for &(k, t, bit) in &r.diff {
                    let s = current[k].bits()[t];
                    let m = s != flipped[k][t];
                    a.uncount(s, m);
                    a.count(bit, m);
                }
                max_lr = max_lr.max(2.0 * (a.log_likelihood() - l0));
            }
        }
        worst.push(max_lr);
    }
    worst.sort_by(f64::total_cmp);
    // The 99th percentile (the maximum for fewer than 100 replicates), plus a margin for the
    // local refinement, which searches between grid values; never below the chi^2(1) 0.1 %
    // point. Every grid value changes thousands of readings, so under the null a candidate is
    // almost always worse than the current model and the bootstrap maximum is often 0: the
    // held-out gate is then the binding one.
    let q = ((worst.len() as f64) * 0.99).ceil() as usize;
    let quantile = worst
        .get(q.saturating_sub(1).min(worst.len().saturating_sub(1)))
        .copied()
        .unwrap_or(f64::INFINITY);
    (quantile * 1.2 + 2.0).max(CHI2_1_P001)
}

/// Node spacing of the force timeline the timing decision reads, in frames: the rows' delay
/// profile's step (a quarter frame), so that its read times fall on nodes (exact there); the
/// refits between them interpolate, and the hypotheses are then judged on exact renders.
const TIMELINE_STEP_FRAMES: f64 = 0.25;

/// The 0.1 % upper point of chi^2 with one degree of freedom.
pub(crate) const CHI2_1_P001: f64 = 10.83;

/// The effect with its continuous parameter multiplied by `s` (`None` for discrete effects).
fn scaled(e: &SensorEffect, s: f64) -> Option<SensorEffect> {
    Some(match *e {
        SensorEffect::Latency { seconds } => SensorEffect::Latency {
            seconds: seconds * s,
        },
        SensorEffect::ContactSpread {
            footprint_x_m,
            footprint_y_m,
        } => SensorEffect::ContactSpread {
            footprint_x_m: footprint_x_m * s,
            footprint_y_m: footprint_y_m * s,
        },
        SensorEffect::RowScanSkew { seconds_per_row } => SensorEffect::RowScanSkew {
            seconds_per_row: seconds_per_row * s,
        },
        SensorEffect::ThresholdScale { factor } => {
            SensorEffect::ThresholdScale { factor: factor * s }
        }
        SensorEffect::Crosstalk { fraction } => SensorEffect::Crosstalk {
            fraction: fraction * s,
        },
        SensorEffect::Hysteresis { fraction } => SensorEffect::Hysteresis {
            fraction: (fraction * s).min(0.95),
        },
        SensorEffect::DeadRow { .. }
        | SensorEffect::DeadColumn { .. }
        | SensorEffect::RandomFlips { .. } => return None,
    })
}

/// Golden-section search of accepted effect `i`'s parameter within +-20 % of its value, the
/// other effects held, on the fit half's likelihood.
fn refine_accepted(
    base: &SensorModel,
    effects: &mut [SensorEffect],
    i: usize,
    data: &Data,
    timeline: Option<&ForceTimeline>,
) -> Result<()> {
    let original = effects[i];
    if scaled(&original, 1.0).is_none() {
        return Ok(());
    }
    let score = |s: f64, effects: &mut [SensorEffect]| -> Result<f64> {
        let Some(e) = scaled(&original, s) else {
            return Ok(f64::NEG_INFINITY);
        };
        effects[i] = e;
        let model = base.with_all(effects.iter());
        let maps = match timeline {
            Some(tl) => SensorRenderer::new(model)?.render_noise_free_with(data.trace, tl)?,
            None => render(&model, data.trace)?,
        };
        Ok(counts(&maps, data.measured, &data.fit_frames).log_likelihood())
    };
    let phi = 0.5 * (5f64.sqrt() - 1.0);
    let (mut a, mut b) = (0.8, 1.25);
    let mut c = b - phi * (b - a);
    let mut d = a + phi * (b - a);
    let (mut fc, mut fd) = (score(c, effects)?, score(d, effects)?);
    for _ in 0..10 {
        if fc >= fd {
            b = d;
            d = c;
            fd = fc;
            c = b - phi * (b - a);
            fc = score(c, effects)?;
        } else {
            a = c;
            c = d;
            fc = fd;
            d = a + phi * (b - a);
            fd = score(d, effects)?;
        }
    }
    let f1 = score(1.0, effects)?;
    let (s_best, f_best) = if fc >= fd { (c, fc) } else { (d, fd) };
    effects[i] = if f_best > f1 {
        scaled(&original, s_best).unwrap_or(original)
    } else {
        original
    };
    Ok(())
}

/// Local refinement of a continuous parameter between its grid neighbours (golden section on
/// the likelihood ratio).
#[allow(clippy::too_many_arguments)] // one call site; the search's state
fn refine(
    kind: EffectKind,
    model: &SensorModel,
    current: &[TaxelMap],
    l0: f64,
    data: &Data,
    top: Rendered,
    others: &[Rendered],
    timeline: &ForceTimeline,
) -> Result<Rendered> {
    let below = others
        .iter()
        .filter(|r| r.value < top.value)
        .map(|r| r.value)
        .fold(f64::NEG_INFINITY, f64::max);
    let above = others
        .iter()
        .filter(|r| r.value > top.value)
        .map(|r| r.value)
        .fold(f64::INFINITY, f64::min);
    if !(below.is_finite() && above.is_finite()) {
        return Ok(top);
    }
    let mut best = top;
    let (mut lo, mut hi) = (below, above);
    for _ in 0..4 {
        for x in [0.5 * (lo + best.value), 0.5 * (best.value + hi)] {
            if let Some(effect) = kind.at(x, model) {
                let r = data.rendered(model, current, l0, effect, x, Some(timeline))?;
                if r.lr > best.lr {
                    best = r;
                }
            }
        }
        let w = 0.25 * (hi - lo);
        lo = (best.value - w).max(lo);
        hi = (best.value + w).min(hi);
    }
    Ok(best)
}

#[allow(clippy::too_many_arguments)] // one call site; every argument is a part of the verdict
fn verdict_text(
    effects: &[SensorEffect],
    gap_before: f64,
    gap_after: f64,
    floor: (f64, f64),
    model_form_floor: f64,
    unexplained: bool,
    rejected: &[Rejected],
    partial: &[Step],
    residual: &Residual,
    calibration: Option<&Calibration>,
    alternatives: &[Alternative],
    profile: Option<&RowDelayProfile>,
    confounded: &[Confounded],
    limits: &[SensorDetectionLimit],
) -> String {
    let pct = |x: f64| format!("{:.2} %", 100.0 * x);
    let mut s = String::new();
    if let Some(g) = calibration.and_then(|c| c.rejected_gap) {
        s.push_str(&format!(
            "A calibration before any effect made the held-out gap worse ({} against the nominal's {}): the search started from the nominal and refitted it after the effects. ",
            pct(g),
            pct(calibration.map_or(0.0, |c| c.gap_nominal)),
        ));
    }
    if let Some(c) = calibration {
        s.push_str(&format!(
            "Calibration: footprint {:.1} x {:.1} mm ({:.2} x {:.2} of the nominal), threshold {:.3} N ({:.2} x); held-out {} -> {}.",
            1e3 * c.model.footprint_x_m,
            1e3 * c.model.footprint_y_m,
            c.footprint_scale[0],
            c.footprint_scale[1],
            c.model.threshold_n,
            c.threshold_scale,
            pct(c.gap_nominal),
            pct(c.gap_calibrated)
        ));
        if !c.far_from_nominal.is_empty() {
            let far: Vec<String> = c
                .far_from_nominal
                .iter()
                .map(|(n, x)| format!("{n} {x:.2} x"))
                .collect();
            s.push_str(&format!(
                " Far from the nominal model: {} (this skin's contact differs from the model's; a wider or narrower contact spread hides here).",
                far.join(", ")
            ));
        }
        s.push(' ');
    }
    let floors = format!(
        "sensor noise {} +- {}, model form {}",
        pct(floor.0),
        pct(floor.1),
        pct(model_form_floor)
    );
    if effects.is_empty() && unexplained {
        s.push_str(&format!(
            "No effect of the library explains the disagreement: held-out {} -> {} (floors: {floors}).",
            pct(gap_before),
            pct(gap_after),
        ));
    } else if effects.is_empty() {
        s.push_str(&format!(
            "No missing effect detected: held-out {} -> {} (floors: {floors}).",
            pct(gap_before),
            pct(gap_after),
        ));
    } else {
        let names: Vec<String> = effects
            .iter()
            .map(|e| serde_json::to_string(e).unwrap_or_else(|_| e.name().to_string()))
            .collect();
        s.push_str(&format!(
            "Missing effect(s), in the order added: {}. Held-out disagreement {} -> {} (floors: {floors}).",
            names.join(", "),
            pct(gap_before),
            pct(gap_after),
        ));
    }
    if unexplained {
        let (row, rate) = residual
            .per_row
            .iter()
            .enumerate()
            .max_by(|a, b| a.1.total_cmp(b.1))
            .map_or((0, 0.0), |(i, r)| (i + 1, *r));
        let (col, crate_) = residual
            .per_column
            .iter()
            .enumerate()
            .max_by(|a, b| a.1.total_cmp(b.1))
            .map_or((0, 0.0), |(i, r)| (i + 1, *r));
        s.push_str(&format!(
            " A structured disagreement remains that no candidate explains (away from the contact's edge: {} against {} noise, dispersion z = {:.1}, persistence z = {:.1}; at the edge {} when the object is slow, {} when fast; worst row {row} at {}, worst column {col} at {}; {:.0} % of it is measured-on/model-off).",
            pct(residual.off_edge_rate),
            pct(floor.0),
            residual.taxel_dispersion_z,
            residual.persistence_z,
            pct(residual.edge_rate_slow),
            pct(residual.edge_rate_fast),
            pct(rate),
            pct(crate_),
            100.0 * residual.measured_on_share
        ));
        if let Some(p) = partial.first() {
            s.push_str(&format!(
                " Partial explanation, kept: {} (held-out {} -> {}).",
                serde_json::to_string(&p.effect).unwrap_or_default(),
                pct(p.holdout_gap_before),
                pct(p.holdout_gap_after)
            ));
        } else if let Some(r) = rejected.first() {
            s.push_str(&format!(
                " Closest partial match: {} (explains {:.0} % of the excess; {}).",
                serde_json::to_string(&r.effect).unwrap_or_default(),
                100.0 * r.explains,
                r.reason
            ));
        }
    }
    if let Some(p) = profile {
        s.push_str(&format!(
            " The held-out rows' own delays: {:.1} ms at row 1, {:+.2} +- {:.2} ms per row over {} rows (one delay for all: {:.1} +- {:.1} ms; detectable here: a skew above {:.2} ms/row).",
            1e3 * p.intercept_s,
            1e3 * p.slope_s_per_row,
            1e3 * p.slope_se_s_per_row,
            p.rows_used,
            1e3 * p.common_delay_s,
            1e3 * p.common_delay_se_s,
            1e3 * SLOPE_Z * p.slope_se_s_per_row
        ));
    }
    for c in confounded {
        let names: Vec<String> = c.effects.iter().map(SensorEffect::to_string).collect();
        s.push_str(&format!(
            " Confounded, not nothing: {} explain this recording alike ({}).",
            names.join(" or "),
            c.reason
        ));
    }
    for a in alternatives {
        let names: Vec<String> = a.effects.iter().map(SensorEffect::to_string).collect();
        s.push_str(&format!(
            " Close alternative: {} fits almost as well (held-out {} against {}); {}.",
            names.join(" + "),
            pct(a.holdout_gap),
            pct(a.named_holdout_gap),
            a.reason
        ));
    }
    if !limits.is_empty() {
        let l: Vec<String> = limits.iter().map(ToString::to_string).collect();
        s.push_str(&format!(
            " Detectable here beside this model (against sensor noise alone): {}.",
            l.join("; ")
        ));
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{generate_measured, scripted_trace};
    use locotouch_tactile::ObjectShape;

    #[test]
    fn a_dead_line_candidate_without_a_replay_is_the_replay_to_the_bit() {
        let shape = ObjectShape::Cylinder {
            radius_m: 0.05,
            length_m: 0.3,
        };
        let trace = scripted_trace(shape, 1.0, 3.0, 100.0, 4).unwrap();
        let model = SensorModel {
            hysteresis: 0.2,
            crosstalk: 0.02,
            latency_s: 0.013,
            ..SensorModel::baseline()
        };
        let measured: Vec<TaxelMap> = generate_measured(&model, &trace, 5)
            .unwrap()
            .into_iter()
            .map(|f| f.taxels)
            .collect();
        let (fit_frames, holdout_frames) = split(&trace, &measured, 1.0).unwrap();
        let data = Data {
            trace: &trace,
            measured: &measured,
            fit_frames,
            holdout_frames,
            block_of: crate::timing::block_ids(&trace.t_s, 1.0),
            taxels: 17 * 13,
            cols: 13,
        };
        let current = render(&model, &trace).unwrap();
        let l0 = counts(&current, &measured, &data.fit_frames).log_likelihood();
        for effect in [
            SensorEffect::DeadRow { row: 9 },
            SensorEffect::DeadColumn { column: 6 },
        ] {
            let fast = data
                .rendered(&model, &current, l0, effect, 0.0, None)
                .unwrap();
            let replay = render(&model.with(&effect), &trace).unwrap();
            assert_eq!(fast.maps, replay, "{effect:?}");
            assert!(fast.maps.iter().map(TaxelMap::count_active).sum::<usize>() > 0);
        }
    }
}
