//! The Gaussian action head with a state-independent log standard deviation.

use rand::Rng;

use crate::param::{Module, Param};

const HALF_LOG_2PI: f32 = 0.918_938_5;

/// A diagonal Gaussian over actions: mean from the actor, `log_std` a free parameter per
/// action dimension (named `log_std`).
#[derive(Debug, Clone, PartialEq)]
pub struct GaussianHead {
    /// `[actions]`.
    pub log_std: Param,
}

impl GaussianHead {
    /// A head with every standard deviation at `initial_std`.
    pub fn new(actions: usize, initial_std: f32) -> Self {
        let mut log_std = Param::zeros("log_std", &[actions]);
        log_std.value.fill(initial_std.ln());
        Self { log_std }
    }

    /// Number of action dimensions.
    pub fn actions(&self) -> usize {
        self.log_std.len()
    }

    /// The standard deviations.
    pub fn std(&self) -> Vec<f32> {
        self.log_std.value.iter().map(|l| l.exp()).collect()
    }

    /// `log p(a | mean)` for each of `batch` rows.
    pub fn log_prob(&self, mean: &[f32], actions: &[f32], out: &mut [f32]) {
        let d = self.actions();
        let ls = &self.log_std.value;
        // Per action dimension, once (the standard deviation is shared by every row).
        let inv_std: Vec<f32> = ls.iter().map(|l| (-l).exp()).collect();
        for ((o, m), a) in out
            .iter_mut()
            .zip(mean.chunks_exact(d))
            .zip(actions.chunks_exact(d))
        {
            let mut s = 0.0;
            for j in 0..d {
                let z = (a[j] - m[j]) * inv_std[j];
                s += -0.5 * z * z - ls[j] - HALF_LOG_2PI;
            }
            *o = s;
        }
    }

    /// Entropy (the same for every state).
    pub fn entropy(&self) -> f32 {
        self.log_std
            .value
            .iter()
            .map(|l| l + 0.5 + HALF_LOG_2PI)
            .sum()
    }

    /// Samples `mean + std * N(0, 1)` into `out`.
    pub fn sample(&self, mean: &[f32], rng: &mut impl Rng, out: &mut [f32]) {
        let d = self.actions();
        for (row, m) in out.chunks_exact_mut(d).zip(mean.chunks_exact(d)) {
            for j in 0..d {
                row[j] = m[j] + self.log_std.value[j].exp() * standard_normal(rng);
            }
        }
    }

    /// Accumulates gradients of `sum_i w_i log p(a_i)`: writes `d/d mean` into `dmean`
    /// (added to what is there) and adds `d/d log_std` to the parameter's gradient.
    pub fn backward_log_prob(
        &mut self,
        mean: &[f32],
        actions: &[f32],
        weights: &[f32],
        dmean: &mut [f32],
    ) {
        let d = self.actions();
        let inv_var: Vec<f32> = self
            .log_std
            .value
            .iter()
            .map(|l| (-2.0 * l).exp())
            .collect();
        for (((dm, m), a), &w) in dmean
            .chunks_exact_mut(d)
            .zip(mean.chunks_exact(d))
            .zip(actions.chunks_exact(d))
            .zip(weights)
        {
            for j in 0..d {
                let diff = a[j] - m[j];
                dm[j] += w * diff * inv_var[j];
                self.log_std.grad[j] += w * (diff * diff * inv_var[j] - 1.0);
            }
        }
    }

    /// Adds `weight * d(entropy)/d(log_std)` to the gradient.
    pub fn backward_entropy(&mut self, weight: f32) {
        self.log_std.grad.iter_mut().for_each(|g| *g += weight);
    }
}

impl Module for GaussianHead {
    fn visit(&self, f: &mut dyn FnMut(&Param)) {
        f(&self.log_std);
    }
    fn visit_mut(&mut self, f: &mut dyn FnMut(&mut Param)) {
        f(&mut self.log_std);
    }
}

/// A standard normal draw (Box-Muller), from any seeded generator.
pub fn standard_normal(rng: &mut impl Rng) -> f32 {
    let u1: f64 = rng.random::<f64>().max(1e-300);
    let u2: f64 = rng.random();
    ((-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()) as f32
}

/// Mean KL(old || new) between two diagonal Gaussians per row (shared std per head).
pub fn kl_divergence(
    mean_old: &[f32],
    log_std_old: &[f32],
    mean_new: &[f32],
    log_std_new: &[f32],
) -> f32 {
    let d = log_std_old.len();
    let rows = mean_old.len() / d.max(1);
    let mut total = 0.0f64;
    // The variances, once per action dimension (shared by every row).
    let var = |ls: &[f32]| -> Vec<f32> { ls.iter().map(|l| (2.0 * l).exp()).collect() };
    let (var_old, var_new) = (var(log_std_old), var(log_std_new));
    for (mo, mn) in mean_old.chunks_exact(d).zip(mean_new.chunks_exact(d)) {
        for j in 0..d {
            let (so2, sn2) = (var_old[j], var_new[j]);
            let diff = mo[j] - mn[j];
            total += f64::from(
                log_std_new[j] - log_std_old[j] + (so2 + diff * diff) / (2.0 * sn2) - 0.5,
            );
        }
    }
    (total / rows.max(1) as f64) as f32
}
