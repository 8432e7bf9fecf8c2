//! Calibration: the baseline's free parameters fitted to a skin before any effect is judged.
//!
//! A real skin's footprint (how far from a taxel a contact still registers) and threshold (how
//! much force it takes) differ from the nominal model's, and so does its contact mechanics;
//! fitted first, they are the skin's calibration, reported apart from the missing effects (a
//! footprint fitted at 0.7 of the nominal is a fact about this skin, not a `contact_spread`
//! found). The search is on the fit half's two-rate flip likelihood: the footprint scale on a
//! wide logarithmic grid (both axes together), then each axis alone, with the threshold
//! profiled out at every footprint (a threshold scan re-uses one force replay).

use locotouch_tactile::TaxelMap;
use serde::{Deserialize, Serialize};

use super::fit::Agreement;
use super::sensor::{SensorModel, SensorRenderer, WorldTrace};
use crate::error::{DiscrepancyError, Result};

/// Settings of the calibration.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct CalibrationConfig {
    /// Footprint scales searched, per axis, relative to the nominal. Default [0.1, 3.0].
    pub footprint_scale_range: [f64; 2],
    /// Threshold scales searched, relative to the nominal. Default [0.05, 20].
    pub threshold_scale_range: [f64; 2],
    /// A calibrated scale outside this band is reported as far from the nominal.
    /// Default [0.8, 1.25].
    pub nominal_band: [f64; 2],
    /// In [`calibrate`] (a healthy reference recording): fit the skin's own delay as well, a
    /// latency of up to `max_latency_frames` frames, kept where it lowers the held-out gap. A
    /// skin whose readings lag the contact (a foam's creep, a switch's snap hysteresis) then
    /// carries that lag into the diagnoses against it, instead of showing it as a latency in
    /// each. Default true. (The diagnosis's own calibration never fits a delay: there a delay is
    /// an effect.)
    pub fit_latency: bool,
    /// Longest delay the reference's latency fit tries, frames. Default 8.
    pub max_latency_frames: f64,
}

impl Default for CalibrationConfig {
    fn default() -> Self {
        Self {
            footprint_scale_range: [0.1, 3.0],
            threshold_scale_range: [0.05, 20.0],
            nominal_band: [0.8, 1.25],
            fit_latency: true,
            max_latency_frames: 8.0,
        }
    }
}

impl CalibrationConfig {
    fn validated(&self) -> Result<&Self> {
        let range = |name, r: [f64; 2]| {
            if r[0].is_finite() && r[1].is_finite() && r[0] > 0.0 && r[1] > r[0] {
                Ok(())
            } else {
                Err(DiscrepancyError::InvalidConfig {
                    name,
                    value: r[0],
                    reason: "needs 0 < low < high",
                })
            }
        };
        range("footprint_scale_range", self.footprint_scale_range)?;
        range("threshold_scale_range", self.threshold_scale_range)?;
        range("nominal_band", self.nominal_band)?;
        if !(self.max_latency_frames.is_finite() && self.max_latency_frames > 0.0) {
            return Err(DiscrepancyError::InvalidConfig {
                name: "max_latency_frames",
                value: self.max_latency_frames,
                reason: "must be > 0",
            });
        }
        Ok(self)
    }
}

/// What the calibration found.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Calibration {
    /// The model calibrated (its effects, if any, kept).
    pub model: SensorModel,
    /// Fitted footprint over the nominal, along base x and y.
    pub footprint_scale: [f64; 2],
    /// Fitted threshold over the nominal.
    pub threshold_scale: f64,
    /// The calibrated parameters outside the nominal band (`footprint_x`, `footprint_y`,
    /// `threshold`), each with its scale: a skin far from the nominal model.
    pub far_from_nominal: Vec<(String, f64)>,
    /// Held-out gap of the nominal model.
    pub gap_nominal: f64,
    /// Held-out gap of the calibrated model.
    pub gap_calibrated: f64,
    /// In a diagnosis: the held-out gap of a first calibration (before any effect) that was
    /// worse than the nominal's and so not used (it absorbed an effect's blur); the search
    /// then started from the nominal and refitted the calibration after each effect, keeping
    /// it where it lowered the held-out gap.
    #[serde(default)]
    pub rejected_gap: Option<f64>,
}

/// The fit-half log-likelihood of maps.
fn log_likelihood(maps: &[TaxelMap], measured: &[TaxelMap], frames: &[usize]) -> f64 {
    let mut a = Agreement::default();
    for &k in frames {
        for (x, y) in maps[k].bits().iter().zip(measured[k].bits()) {
            a.count(*x, *y);
        }
    }
    a.log_likelihood()
}

/// `n` logarithmically spaced values from `lo` to `hi`.
fn log_grid(lo: f64, hi: f64, n: usize) -> Vec<f64> {
    let (a, b) = (lo.ln(), hi.ln());
    (0..n)
        .map(|i| (a + (b - a) * i as f64 / (n - 1).max(1) as f64).exp())
        .collect()
}

/// The best threshold (absolute, N) for a footprint and its log-likelihood.
fn profile_threshold(
    model: &SensorModel,
    trace: &WorldTrace,
    measured: &[TaxelMap],
    frames: &[usize],
    thresholds: &[f64],
) -> Result<(f64, f64)> {
    let mut renderer = SensorRenderer::new(model.clone())?;
    let mut best = (model.threshold_n, f64::NEG_INFINITY);
    if model.hysteresis != 0.0 {
        let forces = renderer.render_forces(trace)?;
        // A Schmitt band makes a reading depend on the one before: threshold the series.
        for &th in thresholds {
            let maps = renderer.maps_from_forces(&forces, th)?;
            let l = log_likelihood(&maps, measured, frames);
            if l > best.1 {
                best = (th, l);
            }
        }
        return Ok(best);
    }
    // Without hysteresis a reading is `force > threshold` (0 on a dead line), and only the fit
    // half's frames are rendered: sort their readings by force once and sweep the thresholds.
    let forces = renderer.render_forces_of(trace, frames)?;
    let mut live: Vec<(f64, bool)> = Vec::with_capacity(frames.len() * 256);
    let mut dead = Agreement::default();
    for (&k, forces_k) in frames.iter().zip(&forces) {
        for (t, (f, m)) in forces_k.iter().zip(measured[k].bits()).enumerate() {
            if renderer.is_dead(t) {
                dead.count(false, *m);
            } else {
                live.push((*f, *m));
            }
        }
    }
    live.sort_by(|a, b| a.0.total_cmp(&b.0));
    let on_total = live.iter().filter(|x| x.1).count() as u64;
    let mut sorted: Vec<f64> = thresholds.to_vec();
    sorted.sort_by(f64::total_cmp);
    // Readings at or below the threshold read 0.
    let (mut i, mut below_on) = (0usize, 0u64);
    for th in sorted {
        while i < live.len() && live[i].0 <= th {
            below_on += u64::from(live[i].1);
            i += 1;
        }
        let below = i as u64;
        let above = live.len() as u64 - below;
        let mut a = dead;
        a.n01 += below_on;
        a.n00 += below - below_on;
        a.n11 += on_total - below_on;
        a.n10 += above - (on_total - below_on);
        let l = a.log_likelihood();
        if l > best.1 {
            best = (th, l);
        }
    }
    Ok(best)
}

/// Fits the footprint (per axis) and the threshold of `start` on `fit_frames`, or with
/// `footprint` false the threshold alone (over the threshold range, then finely around the
/// best); `nominal` is what the scales are reported against.
pub(crate) fn fit(
    start: &SensorModel,
    nominal: &SensorModel,
    trace: &WorldTrace,
    measured: &[TaxelMap],
    fit_frames: &[usize],
    config: &CalibrationConfig,
    footprint: bool,
) -> Result<SensorModel> {
    config.validated()?;
    let [f_lo, f_hi] = config.footprint_scale_range;
    let [t_lo, t_hi] = config.threshold_scale_range;
    let thresholds: Vec<f64> = log_grid(t_lo, t_hi, 81)
        .into_iter()
        .map(|k| k * nominal.threshold_n)
        .collect();
    // The finer threshold grids around a best value stay inside the range searched (three
    // rounds of them would otherwise walk a threshold at the range's edge far past it).
    let (th_lo, th_hi) = (t_lo * nominal.threshold_n, t_hi * nominal.threshold_n);
    let fine_thresholds = |centre: f64, width: f64, n: usize| -> Vec<f64> {
        let mut t: Vec<f64> = log_grid(centre / width, centre * width, n)
            .into_iter()
            .map(|t| t.clamp(th_lo, th_hi))
            .collect();
        t.push(centre);
        t
    };
    // The wide grid and the starting model's own threshold (a sharp optimum there is missed
    // between grid points otherwise).
    let with_start = {
        let mut t = thresholds.clone();
        t.push(start.threshold_n);
        t
    };
    if !footprint {
        let (coarse, _) = profile_threshold(start, trace, measured, fit_frames, &with_start)?;
        let fine = fine_thresholds(coarse, 1.1, 41);
        let (th, _) = profile_threshold(start, trace, measured, fit_frames, &fine)?;
        let mut m = start.clone();
        m.threshold_n = th;
        return Ok(m);
    }
    let with = |sx: f64, sy: f64, th: f64| {
        let mut m = start.clone();
        m.footprint_x_m = nominal.footprint_x_m * sx;
        m.footprint_y_m = nominal.footprint_y_m * sy;
        m.threshold_n = th;
        m
    };
    // Both axes together on the wide grid, and the starting model's own footprint (a sharp
    // optimum there is missed between grid points otherwise).
    let start_scale = [
        start.footprint_x_m / nominal.footprint_x_m,
        start.footprint_y_m / nominal.footprint_y_m,
    ];
    let (thresholds_start, l_start) =
        profile_threshold(start, trace, measured, fit_frames, &with_start)?;
    let mut best = (start_scale[0], start_scale[1], thresholds_start, l_start);
    for s in log_grid(f_lo, f_hi, 23) {
        let (th, l) = profile_threshold(
            &with(s, s, start.threshold_n),
            trace,
            measured,
            fit_frames,
            &thresholds,
        )?;
        if l > best.3 {
            best = (s, s, th, l);
        }
    }
    // Each axis alone, twice, on finer grids around the best; the threshold profiled finely.
    for round in 0..3 {
        let width: f64 = [1.3, 1.12, 1.05][round];
        for axis in 0..2 {
            let centre = if axis == 0 { best.0 } else { best.1 };
            let fine = fine_thresholds(best.2, width.powi(2), 33);
            for s in log_grid(centre / width, centre * width, 7) {
                let s = s.clamp(f_lo, f_hi);
                let (sx, sy) = if axis == 0 { (s, best.1) } else { (best.0, s) };
                let (th, l) =
                    profile_threshold(&with(sx, sy, best.2), trace, measured, fit_frames, &fine)?;
                if l > best.3 {
                    best = (sx, sy, th, l);
                }
            }
        }
    }
    Ok(with(best.0, best.1, best.2))
}

/// The report of a calibrated model against the nominal.
pub(crate) fn report(
    model: SensorModel,
    nominal: &SensorModel,
    gap_nominal: f64,
    gap_calibrated: f64,
    config: &CalibrationConfig,
) -> Calibration {
    let footprint_scale = [
        model.footprint_x_m / nominal.footprint_x_m,
        model.footprint_y_m / nominal.footprint_y_m,
    ];
    let threshold_scale = if nominal.threshold_n > 0.0 {
        model.threshold_n / nominal.threshold_n
    } else {
        1.0
    };
    let [lo, hi] = config.nominal_band;
    let far_from_nominal = [
        ("footprint_x", footprint_scale[0]),
        ("footprint_y", footprint_scale[1]),
        ("threshold", threshold_scale),
    ]
    .into_iter()
    .filter(|(_, s)| !(lo..=hi).contains(s))
    .map(|(n, s)| (n.to_string(), s))
    .collect();
    Calibration {
        model,
        footprint_scale,
        threshold_scale,
        far_from_nominal,
        gap_nominal,
        gap_calibrated,
        rejected_gap: None,
    }
}

/// The skin's own delay: the latency (quarter frames up to `max_latency_frames`, read from
/// a force timeline of `model`'s footprint, the best refined by a parabola) that fits the fit
/// half best, as `model` with it; `None` when no delay fits better than none.
fn fit_own_latency(
    model: &SensorModel,
    trace: &WorldTrace,
    measured: &[TaxelMap],
    fit_frames: &[usize],
    config: &CalibrationConfig,
) -> Result<Option<SensorModel>> {
    let n = trace.t_s.len();
    if n < 2 {
        return Ok(None);
    }
    let frame = (trace.t_s[n - 1] - trace.t_s[0]) / (n - 1) as f64;
    if !frame.is_finite() || frame <= 0.0 {
        return Ok(None);
    }
    let max = config.max_latency_frames * frame;
    let step = 0.25 * frame;
    let timeline = SensorRenderer::new(model.clone())?.timeline(trace, max + frame, step)?;
    let grid: Vec<f64> = (0..=(max / step).floor() as usize)
        .map(|j| j as f64 * step)
        .collect();
    let ll = grid
        .iter()
        .map(|&d| {
            let mut m = model.clone();
            m.latency_s = d;
            let maps = SensorRenderer::new(m)?.render_noise_free_with(trace, &timeline)?;
            Ok(log_likelihood(&maps, measured, fit_frames))
        })
        .collect::<Result<Vec<f64>>>()?;
    let i = super::timing::argmax(&ll);
    let mut m = model.clone();
    m.latency_s = if i == 0 {
        0.0
    } else {
        super::timing::vertex(&ll, &grid, i)
    };
    Ok((m.latency_s != model.latency_s).then_some(m))
}

/// Calibrates `nominal` to a recording: footprint per axis and threshold, fitted on alternate
/// `block_s` blocks, the gap reported on the others. Use it on a recording of the skin known
/// to be healthy, then diagnose other recordings against [`Calibration::model`] with
/// calibration off (`DiagnosisConfig::calibrate = false`): a footprint or threshold that then
/// differs is an effect (`contact_spread`, `threshold_scale`) of those recordings; with
/// `DiagnosisConfig::refit_threshold` as well, the threshold is refitted to each recording and
/// reported, and a footprint that differs is the effect (`contact_spread`).
pub fn calibrate(
    trace: &WorldTrace,
    measured: &[TaxelMap],
    block_s: f64,
    nominal: &SensorModel,
    config: &CalibrationConfig,
) -> Result<Calibration> {
    let (fit_frames, holdout) = super::diagnose::split(trace, measured, block_s)?;
    let mut model = fit(nominal, nominal, trace, measured, &fit_frames, config, true)?;
    let gap = |m: &SensorModel| -> Result<f64> {
        let maps = SensorRenderer::new(m.clone())?.render_noise_free(trace)?;
        Ok(super::diagnose::mean(&super::diagnose::frame_gaps(
            &maps, measured, &holdout,
        )))
    };
    let (g0, mut g1) = (gap(nominal)?, gap(&model)?);
    // The delay, then the footprint and threshold again with it in place (they had absorbed
    // its blur), twice; each round kept where the held-out gap falls.
    for _ in 0..if config.fit_latency { 2 } else { 0 } {
        let Some(delayed) = fit_own_latency(&model, trace, measured, &fit_frames, config)? else {
            break;
        };
        let refit = fit(
            &delayed,
            nominal,
            trace,
            measured,
            &fit_frames,
            config,
            true,
        )?;
        let g = gap(&refit)?;
        if g >= g1 {
            break;
        }
        model = refit;
        g1 = g;
    }
    Ok(report(model, nominal, g0, g1, config))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{generate_measured, scripted_trace};
    use locotouch_tactile::ObjectShape;

    /// 6 s of a scripted cylinder read by `skin` (recording `seed`): the trace, the maps and
    /// the fit half's frames.
    fn recording(skin: &SensorModel, seed: u64) -> (WorldTrace, Vec<TaxelMap>, Vec<usize>) {
        let shape = ObjectShape::Cylinder {
            radius_m: 0.05,
            length_m: 0.3,
        };
        let trace = scripted_trace(shape, 1.0, 6.0, 100.0, seed).unwrap();
        let maps: Vec<TaxelMap> = generate_measured(skin, &trace, seed ^ 0xa5a5)
            .unwrap()
            .into_iter()
            .map(|f| f.taxels)
            .collect();
        let (fit_frames, _) = super::super::diagnose::split(&trace, &maps, 1.0).unwrap();
        (trace, maps, fit_frames)
    }

    #[test]
    fn the_renderers_own_skin_calibrates_to_the_nominal() {
        let nominal = SensorModel::baseline();
        let (trace, maps, fit_frames) = recording(&nominal, 21);
        let ll = |m: &SensorModel| {
            let r = SensorRenderer::new(m.clone())
                .unwrap()
                .render_noise_free(&trace)
                .unwrap();
            log_likelihood(&r, &maps, &fit_frames)
        };
        let fitted = fit(
            &nominal,
            &nominal,
            &trace,
            &maps,
            &fit_frames,
            &CalibrationConfig::default(),
            true,
        )
        .unwrap();
        // A noise-free match is a sharp optimum: the search must not step past it.
        assert!(ll(&fitted) >= ll(&nominal) - 1e-6, "{fitted:?}");
        assert!((fitted.footprint_x_m / nominal.footprint_x_m - 1.0).abs() < 0.1);
        assert!((fitted.threshold_n / nominal.threshold_n - 1.0).abs() < 0.3);
    }

    #[test]
    fn the_fitted_threshold_stays_inside_the_range_searched() {
        let nominal = SensorModel::baseline();
        // A skin far more sensitive than the nominal: its threshold below the default range.
        let skin = SensorModel {
            threshold_n: 0.01 * nominal.threshold_n,
            ..nominal.clone()
        };
        let (trace, maps, fit_frames) = recording(&skin, 22);
        let scale = |config: &CalibrationConfig, footprint: bool| {
            let m = fit(
                &nominal,
                &nominal,
                &trace,
                &maps,
                &fit_frames,
                config,
                footprint,
            )
            .unwrap();
            m.threshold_n / nominal.threshold_n
        };
        let default = CalibrationConfig::default();
        let [lo, hi] = default.threshold_scale_range;
        for footprint in [true, false] {
            let s = scale(&default, footprint);
            assert!((lo..=hi).contains(&s), "footprint {footprint}: scale {s}");
        }
        // With the range opened downwards the same search goes below the default range: the
        // bound above is what kept it inside.
        let wide = CalibrationConfig {
            threshold_scale_range: [0.002, 20.0],
            ..default
        };
        let s = scale(&wide, true);
        assert!(s < lo, "scale {s} with the range opened");
    }

    #[test]
    fn a_reference_carries_the_skins_own_delay_and_a_skin_without_one_gets_none() {
        let lagging = SensorModel {
            footprint_x_m: 0.015,
            latency_s: 0.023,
            ..SensorModel::baseline()
        };
        for (skin, seed) in [(lagging, 31), (SensorModel::baseline(), 32)] {
            let (trace, maps, _) = recording(&skin, seed);
            let cal = calibrate(
                &trace,
                &maps,
                1.0,
                &SensorModel::baseline(),
                &CalibrationConfig::default(),
            )
            .unwrap();
            assert!(
                (cal.model.latency_s - skin.latency_s).abs() < 0.003,
                "{:?} for {:?}",
                cal.model,
                skin
            );
            let off = calibrate(
                &trace,
                &maps,
                1.0,
                &SensorModel::baseline(),
                &CalibrationConfig {
                    fit_latency: false,
                    ..CalibrationConfig::default()
                },
            )
            .unwrap();
            assert_eq!(off.model.latency_s, 0.0);
            assert!(cal.gap_calibrated <= off.gap_calibrated + 1e-12);
        }
    }
}
