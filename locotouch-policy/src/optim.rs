//! Adam and AdamW.

use serde::{Deserialize, Serialize};

use crate::param::{Module, Param};

/// Adam's hyper-parameters; `weight_decay > 0` with `decoupled` gives AdamW.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct AdamConfig {
    /// Learning rate. Default 1e-3.
    pub learning_rate: f32,
    /// First-moment decay. Default 0.9.
    pub beta1: f32,
    /// Second-moment decay. Default 0.999.
    pub beta2: f32,
    /// Denominator epsilon. Default 1e-8.
    pub epsilon: f32,
    /// Weight decay. Default 0 (plain Adam).
    pub weight_decay: f32,
    /// Decoupled weight decay (AdamW) rather than L2 added to the gradient. Default true.
    pub decoupled: bool,
}

impl Default for AdamConfig {
    fn default() -> Self {
        Self {
            learning_rate: 1e-3,
            beta1: 0.9,
            beta2: 0.999,
            epsilon: 1e-8,
            weight_decay: 0.0,
            decoupled: true,
        }
    }
}

impl AdamConfig {
    /// AdamW with PyTorch's default weight decay (0.01).
    pub fn adamw(learning_rate: f32) -> Self {
        Self {
            learning_rate,
            weight_decay: 0.01,
            ..Self::default()
        }
    }
}

/// Adam state: the moments of every parameter, in the module's visiting order.
#[derive(Debug, Clone, PartialEq)]
pub struct Adam {
    /// Hyper-parameters (the learning rate may be changed between steps).
    pub config: AdamConfig,
    /// Steps taken.
    pub step: u64,
    /// First moments, one buffer per parameter.
    pub m: Vec<Vec<f32>>,
    /// Second moments.
    pub v: Vec<Vec<f32>>,
}

impl Adam {
    /// Fresh state for `module`.
    pub fn new(config: AdamConfig, module: &impl Module) -> Self {
        let (mut m, mut v) = (Vec::new(), Vec::new());
        module.visit(&mut |p| {
            m.push(vec![0.0; p.len()]);
            v.push(vec![0.0; p.len()]);
        });
        Self {
            config,
            step: 0,
            m,
            v,
        }
    }

    /// One update of every parameter of `module` from its gradient.
    pub fn step(&mut self, module: &mut impl Module) {
        self.step += 1;
        let c = self.config;
        let bc1 = 1.0 - c.beta1.powi(self.step.min(i32::MAX as u64) as i32);
        let bc2 = 1.0 - c.beta2.powi(self.step.min(i32::MAX as u64) as i32);
        let step_size = c.learning_rate / bc1;
        let mut k = 0;
        let (m_all, v_all) = (&mut self.m, &mut self.v);
        module.visit_mut(&mut |p: &mut Param| {
            let (m, v) = (&mut m_all[k], &mut v_all[k]);
            k += 1;
            if c.weight_decay > 0.0 && c.decoupled {
                let f = 1.0 - c.learning_rate * c.weight_decay;
                p.value.iter_mut().for_each(|w| *w *= f);
            }
            let l2 = if c.weight_decay > 0.0 && !c.decoupled {
                c.weight_decay
            } else {
                0.0
            };
            // Elementwise with no bounds checks, compiled for the CPU's widest vectors (the
            // arithmetic, and so the bits, as element by element).
            pulp::Arch::new().dispatch(
                #[inline(always)]
                || {
                    let elements = p
                        .value
                        .iter_mut()
                        .zip(&p.grad)
                        .zip(m.iter_mut().zip(v.iter_mut()));
                    for ((w, &g), (m, v)) in elements {
                        let g = if l2 > 0.0 { g + l2 * *w } else { g };
                        *m = c.beta1 * *m + (1.0 - c.beta1) * g;
                        *v = c.beta2 * *v + (1.0 - c.beta2) * g * g;
                        let denom = (*v / bc2).sqrt() + c.epsilon;
                        *w -= step_size * *m / denom;
                    }
                },
            );
        });
    }
}
