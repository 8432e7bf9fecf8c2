//! Named parameters with their gradients, and the trait every network implements.

use rand::Rng;

/// One parameter tensor: a stable hierarchical name (`actor.0.weight`), its shape, values and
/// the gradient accumulated by the last backward pass.
#[derive(Debug, Clone, PartialEq)]
pub struct Param {
    /// Hierarchical name, stable across versions (checkpoints are keyed by it).
    pub name: String,
    /// Shape, outermost first (PyTorch's convention: a Linear weight is `[out, in]`).
    pub shape: Vec<usize>,
    /// Values, row-major.
    pub value: Vec<f32>,
    /// Gradient, same layout.
    pub grad: Vec<f32>,
}

impl Param {
    /// A zero parameter.
    pub fn zeros(name: impl Into<String>, shape: &[usize]) -> Self {
        let n = shape.iter().product();
        Self {
            name: name.into(),
            shape: shape.to_vec(),
            value: vec![0.0; n],
            grad: vec![0.0; n],
        }
    }

    /// A parameter drawn from U(-bound, bound) (PyTorch's default for Linear, Conv and GRU).
    pub fn uniform(
        name: impl Into<String>,
        shape: &[usize],
        bound: f32,
        rng: &mut impl Rng,
    ) -> Self {
        let mut p = Self::zeros(name, shape);
        for v in &mut p.value {
            *v = rng.random_range(-bound..=bound);
        }
        p
    }

    /// Number of elements.
    pub fn len(&self) -> usize {
        self.value.len()
    }

    /// True for an empty tensor.
    pub fn is_empty(&self) -> bool {
        self.value.is_empty()
    }
}

/// A network: something with named parameters.
pub trait Module {
    /// Calls `f` on every parameter, in a fixed order.
    fn visit(&self, f: &mut dyn FnMut(&Param));
    /// Calls `f` on every parameter mutably, in the same order.
    fn visit_mut(&mut self, f: &mut dyn FnMut(&mut Param));

    /// Sets every gradient to zero.
    fn zero_grad(&mut self) {
        self.visit_mut(&mut |p| p.grad.fill(0.0));
    }

    /// Total number of parameters.
    fn num_params(&self) -> usize {
        let mut n = 0;
        self.visit(&mut |p| n += p.len());
        n
    }

    /// Global L2 norm of all gradients.
    fn grad_norm(&self) -> f32 {
        let mut s = 0.0f64;
        self.visit(&mut |p| {
            s += p
                .grad
                .iter()
                .map(|g| f64::from(*g) * f64::from(*g))
                .sum::<f64>()
        });
        s.sqrt() as f32
    }

    /// Every parameter's values, flattened in visiting order: the weights a distributed
    /// run's learner sends its workers ([`Module::set_flat_values`] takes them back).
    fn flat_values(&self) -> Vec<f32> {
        let mut flat = Vec::with_capacity(self.num_params());
        self.visit(&mut |p| flat.extend_from_slice(&p.value));
        flat
    }

    /// Sets every parameter's values from `flat` (as [`Module::flat_values`] wrote them);
    /// a `flat` of the wrong length is an error and changes nothing.
    fn set_flat_values(&mut self, flat: &[f32]) -> crate::error::Result<()> {
        crate::error::check_len("flat parameter values", self.num_params(), flat.len())?;
        let mut k = 0;
        self.visit_mut(&mut |p| {
            let n = p.value.len();
            p.value.copy_from_slice(&flat[k..k + n]);
            k += n;
        });
        Ok(())
    }

    /// Scales all gradients so that their global norm is at most `max_norm`; returns the norm
    /// before clipping.
    fn clip_grad_norm(&mut self, max_norm: f32) -> f32 {
        let norm = self.grad_norm();
        if norm > max_norm && norm > 0.0 {
            let scale = max_norm / (norm + 1e-6);
            self.visit_mut(&mut |p| p.grad.iter_mut().for_each(|g| *g *= scale));
        }
        norm
    }
}
