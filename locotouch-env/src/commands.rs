//! Velocity commands and their curriculum.
//!
//! Ranges start at +-0.2 m/s, +-0.1 m/s, +-pi/10 rad/s and grow in 20 bins per axis to the
//! transport maxima +-0.5, +-0.25, +-pi/4. The linear axes (vx, vy together) and the yaw rate
//! grow separately, when every environment has reset since the last check and the mean episode
//! sum of the tracking reward exceeds `exp(-e_th / 0.25) * weight * episode_length_s` (e_th 0.08
//! linear, 0.1 angular); which episodes are averaged, and whether their length is checked, is
//! the [`CurriculumGate`] (default: the authors' gate, each environment's latest episode).
//! The two may differ by at most 4 bins. While ranges grow, each axis samples the newly added
//! lower band with probability 0.15, the previous range with 0.7 and the new upper band with
//! 0.15. Once every range is at its maximum, commands are drawn uniformly over the final ranges
//! (as the authors' sampler does once the ranges stop changing), the share of standing
//! environments drops from 0.1 to 0.05 and the first 50 steps of each episode get a zero
//! command.

use rand::Rng;
use serde::{Deserialize, Serialize};

/// Which episodes decide a curriculum step.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum CurriculumGate {
    /// The authors' gate (LocoTouch `mdp/curriculums.py`): each environment's latest finished
    /// episode, checked once every environment has finished one since the last check. Their
    /// length check compares the mean episode length in steps with 98 % of the episode length
    /// in seconds, so it always passes; that is kept (it is what trained their policies): the
    /// tracking sums alone decide, and they already need long episodes.
    #[default]
    LatestEpisode,
    /// Stricter: every episode finished since the last check is averaged (an environment that
    /// fails often weighs more), and the mean length must exceed 98 % of the episode in steps.
    AllEpisodes,
}

/// Command and curriculum parameters (the random-cylinder transport task's).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct CommandConfig {
    /// Final half-ranges (vx m/s, vy m/s, wz rad/s). Default [0.5, 0.25, pi/4].
    pub max_range: [f32; 3],
    /// Initial half-ranges. Default [0.2, 0.1, pi/10].
    pub start_range: [f32; 3],
    /// Bins from start to max per axis. Default 20.
    pub bins: u32,
    /// The linear and angular bin counts may differ by at most this. Default 4.
    pub max_bin_gap: u32,
    /// Tracking error thresholds (linear m/s, angular rad/s). Default [0.08, 0.1].
    pub error_threshold: [f32; 2],
    /// Tracking sigma of the rewards. Default 0.25.
    pub tracking_sigma: f32,
    /// Probabilities of sampling the new lower band, the previous range and the new upper band.
    /// Default [0.15, 0.7, 0.15].
    pub band_probs: [f32; 3],
    /// Commands are resampled every this many seconds. Default 8.
    pub resample_s: f32,
    /// Share of environments with a zero command, before and after the curriculum. Default [0.1, 0.05].
    pub standing_share: [f32; 2],
    /// Zero-command steps at the start of each episode, before and after. Default [0, 50].
    pub zero_command_steps: [u32; 2],
    /// Which episodes decide a curriculum step. Default [`CurriculumGate::LatestEpisode`].
    pub gate: CurriculumGate,
}

impl Default for CommandConfig {
    fn default() -> Self {
        Self {
            max_range: [0.5, 0.25, std::f32::consts::FRAC_PI_4],
            start_range: [0.2, 0.1, std::f32::consts::PI / 10.0],
            bins: 20,
            max_bin_gap: 4,
            error_threshold: [0.08, 0.1],
            tracking_sigma: 0.25,
            band_probs: [0.15, 0.7, 0.15],
            resample_s: 8.0,
            standing_share: [0.1, 0.05],
            zero_command_steps: [0, 50],
            gate: CurriculumGate::LatestEpisode,
        }
    }
}

/// What the curriculum looks at after a round of episodes.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct CurriculumStats {
    /// Every environment has reset since the last check.
    pub all_reset: bool,
    /// Mean episode length, policy steps.
    pub mean_episode_steps: f32,
    /// Maximum episode length, policy steps.
    pub max_episode_steps: f32,
    /// Episode length, s.
    pub episode_length_s: f32,
    /// Mean per-episode sum of the weighted linear tracking reward (already times the step).
    pub lin_tracking_sum: f32,
    /// Mean per-episode sum of the weighted angular tracking reward.
    pub ang_tracking_sum: f32,
    /// Weights of the two tracking terms.
    pub weights: [f32; 2],
}

/// The curriculum's state: bins completed per group.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Curriculum {
    /// Parameters.
    pub config: CommandConfig,
    /// Linear bins completed.
    pub lin_bins: u32,
    /// Angular bins completed.
    pub ang_bins: u32,
}

impl Curriculum {
    /// A curriculum at its start.
    pub fn new(config: CommandConfig) -> Self {
        Self {
            config,
            lin_bins: 0,
            ang_bins: 0,
        }
    }

    fn range_at(&self, axis: usize, bins: u32) -> f32 {
        let c = &self.config;
        let step = (c.max_range[axis] - c.start_range[axis]) / c.bins.max(1) as f32;
        (c.start_range[axis] + step * bins.min(c.bins) as f32).min(c.max_range[axis])
    }

    /// Current half-ranges (vx, vy, wz).
    pub fn ranges(&self) -> [f32; 3] {
        [
            self.range_at(0, self.lin_bins),
            self.range_at(1, self.lin_bins),
            self.range_at(2, self.ang_bins),
        ]
    }

    /// Half-ranges one bin back (the "previous range" of the sampling rule).
    pub fn previous_ranges(&self) -> [f32; 3] {
        [
            self.range_at(0, self.lin_bins.saturating_sub(1)),
            self.range_at(1, self.lin_bins.saturating_sub(1)),
            self.range_at(2, self.ang_bins.saturating_sub(1)),
        ]
    }

    /// True once every range is at its maximum.
    pub fn finished(&self) -> bool {
        self.lin_bins >= self.config.bins && self.ang_bins >= self.config.bins
    }

    /// Share of environments that stand (zero command).
    pub fn standing_share(&self) -> f32 {
        self.config.standing_share[usize::from(self.finished())]
    }

    /// Zero-command steps at the start of an episode.
    pub fn zero_command_steps(&self) -> u32 {
        self.config.zero_command_steps[usize::from(self.finished())]
    }

    /// Applies the expansion rule; returns whether any range grew.
    pub fn update(&mut self, s: &CurriculumStats) -> bool {
        let c = self.config.clone();
        // The authors compare steps with seconds (see `CurriculumGate::LatestEpisode`).
        let length_bound = match c.gate {
            CurriculumGate::LatestEpisode => 0.98 * s.episode_length_s,
            CurriculumGate::AllEpisodes => 0.98 * s.max_episode_steps,
        };
        if !s.all_reset || s.mean_episode_steps <= length_bound {
            return false;
        }
        let good = |e_th: f32, weight: f32, sum: f32| {
            sum > (-e_th / c.tracking_sigma).exp() * weight * s.episode_length_s
        };
        let lin_ok = good(c.error_threshold[0], s.weights[0], s.lin_tracking_sum)
            && self.lin_bins < c.bins
            && self.lin_bins < self.ang_bins + c.max_bin_gap;
        let ang_ok = good(c.error_threshold[1], s.weights[1], s.ang_tracking_sum)
            && self.ang_bins < c.bins
            && self.ang_bins < self.lin_bins + c.max_bin_gap;
        self.lin_bins += u32::from(lin_ok);
        self.ang_bins += u32::from(ang_ok);
        lin_ok || ang_ok
    }

    /// Draws a command: with probability `standing_share` zero, else each axis from the
    /// band rule.
    pub fn sample(&self, rng: &mut impl Rng) -> [f32; 3] {
        if rng.random::<f32>() < self.standing_share() {
            return [0.0; 3];
        }
        let (cur, prev) = (self.ranges(), self.previous_ranges());
        if self.finished() {
            return std::array::from_fn(|axis| rng.random_range(-cur[axis]..=cur[axis]));
        }
        let p = self.config.band_probs;
        let mut cmd = [0.0; 3];
        for axis in 0..3 {
            let (r, q) = (cur[axis], prev[axis]);
            let u: f32 = rng.random();
            cmd[axis] = if r <= q || (u >= p[0] && u < p[0] + p[1]) {
                rng.random_range(-q..=q)
            } else if u < p[0] {
                rng.random_range(-r..=-q)
            } else {
                rng.random_range(q..=r)
            };
        }
        cmd
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    fn passing(weights: [f32; 2]) -> CurriculumStats {
        CurriculumStats {
            all_reset: true,
            mean_episode_steps: 995.0,
            max_episode_steps: 1000.0,
            episode_length_s: 20.0,
            lin_tracking_sum: 0.9 * weights[0] * 20.0,
            ang_tracking_sum: 0.9 * weights[1] * 20.0,
            weights,
        }
    }

    #[test]
    fn ranges_grow_bin_by_bin_to_the_maxima() {
        let mut c = Curriculum::new(CommandConfig::default());
        assert!((c.ranges()[0] - 0.2).abs() < 1e-6);
        let s = passing([1.0, 0.5]);
        for _ in 0..30 {
            c.update(&s);
        }
        assert!(c.finished());
        let r = c.ranges();
        assert!(
            (r[0] - 0.5).abs() < 1e-6
                && (r[1] - 0.25).abs() < 1e-6
                && (r[2] - std::f32::consts::FRAC_PI_4).abs() < 1e-6
        );
        assert_eq!(c.standing_share(), 0.05);
        assert_eq!(c.zero_command_steps(), 50);
    }

    #[test]
    fn the_rule_checks_length_in_steps_tracking_and_the_bin_gap() {
        let mut c = Curriculum::new(CommandConfig {
            gate: CurriculumGate::AllEpisodes,
            ..CommandConfig::default()
        });
        let mut s = passing([1.0, 0.5]);
        s.mean_episode_steps = 500.0; // half the episodes die early: no growth
        assert!(!c.update(&s));
        let mut s = passing([1.0, 0.5]);
        s.ang_tracking_sum = 0.0; // yaw tracking poor: only linear grows, at most 4 bins ahead
        for _ in 0..10 {
            c.update(&s);
        }
        assert_eq!((c.lin_bins, c.ang_bins), (4, 0));
        let mut s = passing([1.0, 0.5]);
        s.all_reset = false;
        assert!(!c.update(&s));
    }

    #[test]
    fn after_the_last_bin_commands_are_uniform_over_the_final_ranges() {
        let mut c = Curriculum::new(CommandConfig {
            standing_share: [0.0, 0.0],
            ..CommandConfig::default()
        });
        c.lin_bins = c.config.bins;
        c.ang_bins = c.config.bins;
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
        let n = 20_000;
        let mut inner = 0;
        for _ in 0..n {
            let cmd = c.sample(&mut rng);
            assert!(cmd[0].abs() <= 0.5 + 1e-6);
            if cmd[0].abs() <= 0.25 {
                inner += 1;
            }
        }
        // Uniform: half inside +-0.25; the band rule would put about 0.35 there.
        let share = inner as f32 / n as f32;
        assert!((share - 0.5).abs() < 0.02, "inner share {share}");
    }

    #[test]
    fn the_authors_gate_ignores_the_length_and_the_strict_gate_checks_it() {
        let mut s = passing([1.0, 0.5]);
        s.mean_episode_steps = 500.0; // 500 steps > 0.98 * 20 "seconds"
        let mut authors = Curriculum::new(CommandConfig::default());
        assert!(authors.update(&s));
        let mut strict = Curriculum::new(CommandConfig {
            gate: CurriculumGate::AllEpisodes,
            ..CommandConfig::default()
        });
        assert!(!strict.update(&s));
    }

    #[test]
    fn samples_stay_in_range_and_follow_the_band_rule() {
        let mut c = Curriculum::new(CommandConfig {
            standing_share: [0.0, 0.0],
            ..CommandConfig::default()
        });
        c.lin_bins = 10;
        c.ang_bins = 10;
        let (cur, prev) = (c.ranges(), c.previous_ranges());
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(1);
        let mut outer = 0;
        let n = 20_000;
        for _ in 0..n {
            let cmd = c.sample(&mut rng);
            for a in 0..3 {
                assert!(cmd[a].abs() <= cur[a] + 1e-6);
            }
            if cmd[0].abs() > prev[0] {
                outer += 1;
            }
        }
        let share = outer as f32 / n as f32;
        assert!(
            (share - 0.3).abs() < 0.02,
            "new bands drawn {share} of the time"
        );
    }
}
