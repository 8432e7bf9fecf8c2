//! The tactile student: a CNN over the tactile map, a GRU memory, an MLP encoder, and an MLP
//! backbone over proprioception and the tactile embedding.
//!
//! Default shape (the authors' code; the paper's table is the same network):
//! tactile `(2, 17, 13)` -> Conv 2->24 k4, ReLU -> MaxPool 2 -> Conv 24->24 k3, ReLU ->
//! Conv 24->24 k2, ReLU -> flatten 192 -> Linear 64; GRU 64 -> 512; MLP 512-256-128-64-64 ELU;
//! backbone (270 + 64) -> 512-256-128 -> 12, ELU.

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use crate::error::{PolicyError, Result, check_len};
use crate::layers::{
    Activation, Conv2d, Gru, GruScratch, GruSequenceScratch, GruStepCache, Linear, MaxPool2d,
};
use crate::mlp::{Mlp, MlpCache};
use crate::pair::Team;
use crate::param::{Module, Param};
use crate::tensor::{Par, ensure_len};

/// What carries information across time steps.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Memory {
    /// A GRU (the paper's student).
    #[default]
    Gru,
    /// A feed-forward layer of the same width with ELU: a memoryless baseline.
    None,
}

/// Shape of the student network.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct StudentConfig {
    /// Proprioception width (6 frames x 45). Default 270.
    pub proprio_dim: usize,
    /// Tactile channels. Default 2 (the binary map twice).
    pub tactile_channels: usize,
    /// Tactile rows. Default 17.
    pub tactile_rows: usize,
    /// Tactile columns. Default 13.
    pub tactile_cols: usize,
    /// Channels of the three convolutions. Default 24.
    pub conv_channels: usize,
    /// Tactile embedding width after the CNN. Default 64.
    pub tactile_embedding: usize,
    /// GRU or memoryless. Default GRU.
    pub memory: Memory,
    /// Memory width. Default 512.
    pub memory_hidden: usize,
    /// Hidden widths of the MLP after the memory. Default [256, 128, 64].
    pub encoder_hidden: Vec<usize>,
    /// Output width of that MLP. Default 64.
    pub encoder_out: usize,
    /// Backbone hidden widths. Default [512, 256, 128].
    pub backbone_hidden: Vec<usize>,
    /// Actions. Default 12.
    pub actions: usize,
    /// Seed of the initial weights. Default 0.
    pub seed: u64,
}

impl Default for StudentConfig {
    fn default() -> Self {
        Self {
            proprio_dim: 270,
            tactile_channels: 2,
            tactile_rows: 17,
            tactile_cols: 13,
            conv_channels: 24,
            tactile_embedding: 64,
            memory: Memory::Gru,
            memory_hidden: 512,
            encoder_hidden: vec![256, 128, 64],
            encoder_out: 64,
            backbone_hidden: vec![512, 256, 128],
            actions: 12,
            seed: 0,
        }
    }
}

impl StudentConfig {
    /// Width of one tactile input, `channels * rows * cols`.
    pub fn tactile_dim(&self) -> usize {
        self.tactile_channels * self.tactile_rows * self.tactile_cols
    }

    /// Spatial sizes after conv 1, the pool, conv 2 and conv 3.
    fn sizes(&self) -> Result<[(usize, usize); 4]> {
        let (h, w) = (self.tactile_rows, self.tactile_cols);
        let s1 = (h.checked_sub(3), w.checked_sub(3));
        let (Some(h1), Some(w1)) = s1 else {
            return Err(PolicyError::InvalidConfig {
                name: "tactile_rows/cols",
                value: h.min(w) as f64,
                reason: "must be >= 4",
            });
        };
        let (hp, wp) = (h1 / 2, w1 / 2);
        let (Some(h2), Some(w2)) = (hp.checked_sub(2), wp.checked_sub(2)) else {
            return Err(PolicyError::InvalidConfig {
                name: "tactile_rows/cols",
                value: h.min(w) as f64,
                reason: "too small for the CNN",
            });
        };
        let (Some(h3), Some(w3)) = (h2.checked_sub(1), w2.checked_sub(1)) else {
            return Err(PolicyError::InvalidConfig {
                name: "tactile_rows/cols",
                value: h.min(w) as f64,
                reason: "too small for the CNN",
            });
        };
        if h3 == 0 || w3 == 0 {
            return Err(PolicyError::InvalidConfig {
                name: "tactile_rows/cols",
                value: h.min(w) as f64,
                reason: "too small for the CNN",
            });
        }
        Ok([(h1, w1), (hp, wp), (h2, w2), (h3, w3)])
    }
}

/// The student network. Parameters are named `tactile.cnn.{0,3,5}`, `tactile.proj`,
/// `tactile.gru` (or `tactile.ff`), `tactile.mlp.*` and `backbone.*`.
#[derive(Debug, Clone)]
pub struct Student {
    /// The configuration.
    pub config: StudentConfig,
    conv1: Conv2d,
    conv2: Conv2d,
    conv3: Conv2d,
    proj: Linear,
    gru: Option<Gru>,
    ff: Option<Linear>,
    encoder: Mlp,
    backbone: Mlp,
    sizes: [(usize, usize); 4],
}

/// Activations of one sequence forward pass, reused across calls.
#[derive(Debug, Clone, Default)]
pub struct StudentCache {
    steps: usize,
    batch: usize,
    tactile: Vec<f32>,
    cols1: Vec<f32>,
    out1: Vec<f32>,
    pooled: Vec<f32>,
    argmax: Vec<u32>,
    cols2: Vec<f32>,
    out2: Vec<f32>,
    cols3: Vec<f32>,
    out3: Vec<f32>,
    proj_out: Vec<f32>,
    hidden: Vec<f32>,
    gru_steps: Vec<GruStepCache>,
    gru_scratch: GruScratch,
    gru_backward: GruSequenceScratch,
    dcols: Vec<f32>,
    encoder: MlpCache,
    backbone_in: Vec<f32>,
    backbone: MlpCache,
    tmp: Vec<f32>,
    tmp2: Vec<f32>,
    // backward scratch
    d_in: Vec<f32>,
    d_hidden: Vec<f32>,
    d_proj: Vec<f32>,
    d_flat: Vec<f32>,
    d_a: Vec<f32>,
    d_b: Vec<f32>,
}

impl StudentCache {
    /// The actions of the last forward pass, `[steps * batch, actions]` time-major.
    pub fn actions(&self) -> &[f32] {
        self.backbone.output()
    }

    /// The memory state after the last step, `[batch, memory_hidden]`.
    pub fn last_hidden(&self, hidden: usize) -> &[f32] {
        let n = self.steps * self.batch * hidden;
        &self.hidden[n - self.batch * hidden..n]
    }
}

impl Student {
    /// Builds and initialises the network from `config.seed`.
    pub fn new(config: StudentConfig) -> Result<Self> {
        let sizes = config.sizes()?;
        for (name, v) in [
            ("proprio_dim", config.proprio_dim),
            ("conv_channels", config.conv_channels),
            ("tactile_embedding", config.tactile_embedding),
            ("memory_hidden", config.memory_hidden),
            ("encoder_out", config.encoder_out),
            ("actions", config.actions),
            ("tactile_channels", config.tactile_channels),
        ] {
            if v == 0 {
                return Err(PolicyError::InvalidConfig {
                    name,
                    value: 0.0,
                    reason: "must be >= 1",
                });
            }
        }
        let mut rng = ChaCha8Rng::seed_from_u64(config.seed);
        let c = config.conv_channels;
        let conv1 = Conv2d::new("tactile.cnn.0", config.tactile_channels, c, 4, &mut rng);
        let conv2 = Conv2d::new("tactile.cnn.3", c, c, 3, &mut rng);
        let conv3 = Conv2d::new("tactile.cnn.5", c, c, 2, &mut rng);
        let flat = c * sizes[3].0 * sizes[3].1;
        let proj = Linear::new("tactile.proj", flat, config.tactile_embedding, &mut rng);
        let (gru, ff) = match config.memory {
            Memory::Gru => (
                Some(Gru::new(
                    "tactile.gru",
                    config.tactile_embedding,
                    config.memory_hidden,
                    &mut rng,
                )),
                None,
            ),
            Memory::None => (
                None,
                Some(Linear::new(
                    "tactile.ff",
                    config.tactile_embedding,
                    config.memory_hidden,
                    &mut rng,
                )),
            ),
        };
        let mut enc_dims = vec![config.memory_hidden];
        enc_dims.extend_from_slice(&config.encoder_hidden);
        enc_dims.push(config.encoder_out);
        let encoder = Mlp::new(
            "tactile.mlp",
            &enc_dims,
            Activation::Elu,
            Activation::Identity,
            &mut rng,
        );
        let mut bb = vec![config.proprio_dim + config.encoder_out];
        bb.extend_from_slice(&config.backbone_hidden);
        bb.push(config.actions);
        let backbone = Mlp::new(
            "backbone",
            &bb,
            Activation::Elu,
            Activation::Identity,
            &mut rng,
        );
        Ok(Self {
            config,
            conv1,
            conv2,
            conv3,
            proj,
            gru,
            ff,
            encoder,
            backbone,
            sizes,
        })
    }

    /// Flattened width of the CNN output (192 for the default).
    pub fn cnn_flat_dim(&self) -> usize {
        self.config.conv_channels * self.sizes[3].0 * self.sizes[3].1
    }

    /// Forward over a time-major sequence batch: `proprio [steps * batch, proprio_dim]`,
    /// `tactile [steps * batch, tactile_dim]`, initial memory `h0 [batch, memory_hidden]`
    /// (zeros when `None`). Actions are in `cache.actions()`.
    #[allow(clippy::too_many_arguments)]
    pub fn forward(
        &self,
        proprio: &[f32],
        tactile: &[f32],
        steps: usize,
        batch: usize,
        h0: Option<&[f32]>,
        cache: &mut StudentCache,
        par: Par,
    ) -> Result<()> {
        let cfg = &self.config;
        let rows = steps * batch;
        self.check_inputs(proprio, tactile, rows)?;
        let hd = cfg.memory_hidden;
        if let Some(h) = h0 {
            check_len("student initial memory", batch * hd, h.len())?;
        }
        cache.steps = steps;
        cache.batch = batch;
        self.encode_tactile(tactile, rows, cache, par);
        // Memory.
        ensure_len(&mut cache.hidden, rows * hd);
        match (&self.gru, &self.ff) {
            (Some(gru), _) => {
                cache.gru_steps.resize_with(steps, GruStepCache::default);
                let h0 = match h0 {
                    Some(h) => h,
                    None => {
                        cache.tmp.clear();
                        cache.tmp.resize(batch * hd, 0.0);
                        &cache.tmp
                    }
                };
                gru.sequence_forward(
                    &cache.proj_out,
                    h0,
                    steps,
                    batch,
                    &mut cache.hidden[..rows * hd],
                    &mut cache.gru_steps[..steps],
                    &mut cache.gru_scratch,
                    par,
                );
            }
            (None, Some(ff)) => {
                ff.forward(&cache.proj_out, rows, &mut cache.hidden, par);
                Activation::Elu.forward_inplace(&mut cache.hidden);
            }
            _ => unreachable!("a student has exactly one memory module"),
        }
        // Encoder MLP, then the backbone on [proprio, embedding].
        let emb = self
            .encoder
            .forward(&cache.hidden, rows, &mut cache.encoder, par);
        let (p, eo) = (cfg.proprio_dim, cfg.encoder_out);
        ensure_len(&mut cache.backbone_in, rows * (p + eo));
        for r in 0..rows {
            let dst = &mut cache.backbone_in[r * (p + eo)..(r + 1) * (p + eo)];
            dst[..p].copy_from_slice(&proprio[r * p..(r + 1) * p]);
            dst[p..].copy_from_slice(&emb[r * eo..(r + 1) * eo]);
        }
        self.backbone
            .forward(&cache.backbone_in, rows, &mut cache.backbone, par);
        Ok(())
    }

    /// Checks `rows` rows of proprioception and tactile input against the configuration.
    fn check_inputs(&self, proprio: &[f32], tactile: &[f32], rows: usize) -> Result<()> {
        let cfg = &self.config;
        check_len(
            "student proprioception",
            rows * cfg.proprio_dim,
            proprio.len(),
        )?;
        check_len("student tactile", rows * cfg.tactile_dim(), tactile.len())
    }

    fn encode_tactile(&self, tactile: &[f32], rows: usize, cache: &mut StudentCache, par: Par) {
        let cfg = &self.config;
        let c = cfg.conv_channels;
        let [(h1, w1), (hp, wp), (h2, w2), (h3, w3)] = self.sizes;
        ensure_len(&mut cache.tactile, tactile.len());
        cache.tactile.copy_from_slice(tactile);
        ensure_len(&mut cache.out1, rows * c * h1 * w1);
        self.conv1.forward(
            &cache.tactile,
            rows,
            cfg.tactile_rows,
            cfg.tactile_cols,
            &mut cache.out1,
            &mut cache.cols1,
            &mut cache.tmp,
            par,
        );
        Activation::Relu.forward_inplace(&mut cache.out1);
        ensure_len(&mut cache.pooled, rows * c * hp * wp);
        MaxPool2d::forward(
            &cache.out1,
            rows * c,
            h1,
            w1,
            &mut cache.pooled,
            &mut cache.argmax,
        );
        ensure_len(&mut cache.out2, rows * c * h2 * w2);
        self.conv2.forward(
            &cache.pooled,
            rows,
            hp,
            wp,
            &mut cache.out2,
            &mut cache.cols2,
            &mut cache.tmp,
            par,
        );
        Activation::Relu.forward_inplace(&mut cache.out2);
        ensure_len(&mut cache.out3, rows * c * h3 * w3);
        self.conv3.forward(
            &cache.out2,
            rows,
            h2,
            w2,
            &mut cache.out3,
            &mut cache.cols3,
            &mut cache.tmp,
            par,
        );
        Activation::Relu.forward_inplace(&mut cache.out3);
        ensure_len(&mut cache.proj_out, rows * cfg.tactile_embedding);
        self.proj
            .forward(&cache.out3, rows, &mut cache.proj_out, par);
    }

    /// Backward through the last [`Student::forward`] from `d_actions` (time-major, like the
    /// actions); accumulates every parameter gradient (backpropagation through time).
    pub fn backward(
        &mut self,
        cache: &mut StudentCache,
        d_actions: &[f32],
        par: Par,
    ) -> Result<()> {
        let cfg = self.config.clone();
        let (steps, batch) = (cache.steps, cache.batch);
        let rows = steps * batch;
        check_len(
            "student action gradient",
            rows * cfg.actions,
            d_actions.len(),
        )?;
        let (p, eo, hd) = (cfg.proprio_dim, cfg.encoder_out, cfg.memory_hidden);
        ensure_len(&mut cache.d_in, rows * (p + eo));
        self.backbone
            .backward(&mut cache.backbone, d_actions, Some(&mut cache.d_in), par);
        let mut d_emb = std::mem::take(&mut cache.d_a);
        ensure_len(&mut d_emb, rows * eo);
        for r in 0..rows {
            d_emb[r * eo..(r + 1) * eo]
                .copy_from_slice(&cache.d_in[r * (p + eo) + p..(r + 1) * (p + eo)]);
        }
        ensure_len(&mut cache.d_hidden, rows * hd);
        self.encoder
            .backward(&mut cache.encoder, &d_emb, Some(&mut cache.d_hidden), par);
        cache.d_a = d_emb;
        let e = cfg.tactile_embedding;
        ensure_len(&mut cache.d_proj, rows * e);
        match (&mut self.gru, &mut self.ff) {
            (Some(gru), _) => {
                gru.sequence_backward(
                    &cache.gru_steps[..steps],
                    &cache.proj_out,
                    &cache.d_hidden,
                    batch,
                    &mut cache.d_proj,
                    &mut cache.gru_backward,
                    par,
                );
            }
            (None, Some(ff)) => {
                let mut dz = std::mem::take(&mut cache.d_b);
                ensure_len(&mut dz, rows * hd);
                Activation::Elu.backward_from_output(&cache.hidden, &cache.d_hidden, &mut dz);
                ff.backward(&cache.proj_out, &dz, rows, Some(&mut cache.d_proj), par);
                cache.d_b = dz;
            }
            _ => unreachable!("a student has exactly one memory module"),
        }
        // Tactile CNN.
        let c = cfg.conv_channels;
        let [(h1, w1), (hp, wp), (h2, w2), (h3, w3)] = self.sizes;
        ensure_len(&mut cache.d_flat, rows * c * h3 * w3);
        self.proj.backward(
            &cache.out3,
            &cache.d_proj,
            rows,
            Some(&mut cache.d_flat),
            par,
        );
        let mut dz = std::mem::take(&mut cache.d_b);
        ensure_len(&mut dz, cache.d_flat.len());
        Activation::Relu.backward_from_output(&cache.out3, &cache.d_flat, &mut dz);
        let mut d2 = std::mem::take(&mut cache.tmp2);
        ensure_len(&mut d2, rows * c * h2 * w2);
        let mut dcols = std::mem::take(&mut cache.dcols);
        self.conv3.backward(
            &cache.cols3,
            &dz,
            rows,
            h2,
            w2,
            Some(&mut d2),
            &mut cache.tmp,
            &mut dcols,
            par,
        );
        ensure_len(&mut dz, d2.len());
        Activation::Relu.backward_from_output(&cache.out2, &d2, &mut dz);
        ensure_len(&mut d2, rows * c * hp * wp);
        self.conv2.backward(
            &cache.cols2,
            &dz,
            rows,
            hp,
            wp,
            Some(&mut d2),
            &mut cache.tmp,
            &mut dcols,
            par,
        );
        let mut dpool_in = std::mem::take(&mut cache.d_hidden);
        ensure_len(&mut dpool_in, rows * c * h1 * w1);
        MaxPool2d::backward(&d2, &cache.argmax, &mut dpool_in);
        ensure_len(&mut dz, dpool_in.len());
        Activation::Relu.backward_from_output(&cache.out1, &dpool_in, &mut dz);
        self.conv1.backward(
            &cache.cols1,
            &dz,
            rows,
            cfg.tactile_rows,
            cfg.tactile_cols,
            None,
            &mut cache.tmp,
            &mut dcols,
            par,
        );
        cache.d_hidden = dpool_in;
        cache.tmp2 = d2;
        cache.d_b = dz;
        cache.dcols = dcols;
        Ok(())
    }
}

impl Module for Student {
    fn visit(&self, f: &mut dyn FnMut(&Param)) {
        self.conv1.visit(f);
        self.conv2.visit(f);
        self.conv3.visit(f);
        self.proj.visit(f);
        if let Some(g) = &self.gru {
            g.visit(f);
        }
        if let Some(l) = &self.ff {
            l.visit(f);
        }
        self.encoder.visit(f);
        self.backbone.visit(f);
    }
    fn visit_mut(&mut self, f: &mut dyn FnMut(&mut Param)) {
        self.conv1.visit_mut(f);
        self.conv2.visit_mut(f);
        self.conv3.visit_mut(f);
        self.proj.visit_mut(f);
        if let Some(g) = &mut self.gru {
            g.visit_mut(f);
        }
        if let Some(l) = &mut self.ff {
            l.visit_mut(f);
        }
        self.encoder.visit_mut(f);
        self.backbone.visit_mut(f);
    }
}

/// The student in a control loop: one step at a time for one robot (or a fixed batch), its
/// memory carried between calls. Allocates nothing per call once built.
#[derive(Debug)]
pub struct StudentRuntime {
    student: Student,
    batch: usize,
    hidden: Vec<f32>,
    cache: StudentCache,
    par: Par,
    /// With two or more threads at a batch of a few robots: a helper thread that runs each
    /// step beside this one, each computing half of every large product (`pair`).
    team: Option<Team<TeamInput>>,
    /// The student was replaced since the last step (the helper's copy must follow).
    replaced: bool,
}

/// One step's input to the runtime's helper thread.
#[derive(Debug, Default)]
struct TeamInput {
    proprio: Vec<f32>,
    tactile: Vec<f32>,
    hidden: Vec<f32>,
    /// A new network (after `replace_student`).
    student: Option<Box<Student>>,
}

/// The helper thread of a runtime with two threads: its own copy of the network and of the
/// step's buffers.
fn spawn_team(student: &Student, batch: usize) -> Result<Team<TeamInput>> {
    let mut student = student.clone();
    let mut cache = StudentCache::default();
    Team::spawn("locotouch-student-helper", move |input: &mut TeamInput| {
        if let Some(new) = input.student.take() {
            student = *new;
        }
        // The same pass as the runtime's, on the same (validated) input; its actions are the
        // runtime's to the bit and are dropped.
        let _ = student.forward(
            &input.proprio,
            &input.tactile,
            1,
            batch,
            Some(&input.hidden),
            &mut cache,
            Par::Seq,
        );
    })
    .map_err(|source| PolicyError::Thread {
        what: "the student runtime's helper thread",
        source,
    })
}

impl Clone for StudentRuntime {
    /// A clone with a helper thread of its own (where this runtime has one and a thread can
    /// be started; otherwise it runs on one thread, with the same results).
    fn clone(&self) -> Self {
        Self {
            student: self.student.clone(),
            batch: self.batch,
            hidden: self.hidden.clone(),
            cache: self.cache.clone(),
            par: self.par,
            team: self
                .team
                .as_ref()
                .and_then(|_| spawn_team(&self.student, self.batch).ok()),
            replaced: false,
        }
    }
}

impl StudentRuntime {
    /// A runtime for `batch` robots (1 on the real robot), memory at zero.
    ///
    /// With `par` of two or more threads and a batch of at most 4, the runtime starts a
    /// helper thread of its own that runs each step beside the caller's, the two computing
    /// half of each large product (a batch-1 step is bound by streaming the weights; the
    /// helper spins for 0.3 ms after a step, then parks). The actions are the same bits with
    /// or without it.
    pub fn new(student: Student, batch: usize, par: Par) -> Result<Self> {
        let hidden = vec![0.0; batch * student.config.memory_hidden];
        let team = if par.degree() >= 2 && batch <= crate::tensor::FEW_ROWS {
            Some(spawn_team(&student, batch)?)
        } else {
            None
        };
        let mut rt = Self {
            student,
            batch,
            hidden,
            cache: StudentCache::default(),
            par,
            team,
            replaced: false,
        };
        // Warm the buffers so that the first control step does not allocate.
        let (p, t) = (
            rt.student.config.proprio_dim,
            rt.student.config.tactile_dim(),
        );
        let zeros_p = vec![0.0; batch * p];
        let zeros_t = vec![0.0; batch * t];
        let mut out = vec![0.0; batch * rt.student.config.actions];
        rt.step(&zeros_p, &zeros_t, &mut out)?;
        if rt.team.is_some() {
            // The helper swaps its input buffers with the runtime's each step: both sets are
            // filled once after two steps.
            rt.step(&zeros_p, &zeros_t, &mut out)?;
        }
        rt.reset();
        Ok(rt)
    }

    /// Swaps in new weights of the same shape (a student trained further), keeping every
    /// robot's memory.
    pub fn replace_student(&mut self, student: Student) -> Result<()> {
        if student.config != self.student.config {
            return Err(PolicyError::InvalidConfig {
                name: "student",
                value: student.config.memory_hidden as f64,
                reason: "the runtime's new student must have the same shape",
            });
        }
        self.student = student;
        self.replaced = true;
        Ok(())
    }

    /// Zeroes the memory of every robot (when policy mode starts, or an episode ends).
    pub fn reset(&mut self) {
        self.hidden.fill(0.0);
    }

    /// Zeroes the memory of robot `i`.
    pub fn reset_one(&mut self, i: usize) {
        let hd = self.student.config.memory_hidden;
        if let Some(h) = self.hidden.get_mut(i * hd..(i + 1) * hd) {
            h.fill(0.0);
        }
    }

    /// One control step: `proprio [batch, proprio_dim]`, `tactile [batch, tactile_dim]` ->
    /// `actions [batch, actions]`.
    pub fn step(&mut self, proprio: &[f32], tactile: &[f32], actions: &mut [f32]) -> Result<()> {
        check_len(
            "runtime actions",
            self.batch * self.student.config.actions,
            actions.len(),
        )?;
        // Checked before the helper is given the input (its pass must make the same products).
        self.student.check_inputs(proprio, tactile, self.batch)?;
        let (student, hidden, cache, par, batch) = (
            &self.student,
            &self.hidden,
            &mut self.cache,
            self.par,
            self.batch,
        );
        let mut forward = || student.forward(proprio, tactile, 1, batch, Some(hidden), cache, par);
        match &mut self.team {
            // The input is valid (checked above): the helper's pass makes the same products.
            Some(team) => {
                let replaced = std::mem::take(&mut self.replaced);
                team.run(
                    |input| {
                        input.proprio.clear();
                        input.proprio.extend_from_slice(proprio);
                        input.tactile.clear();
                        input.tactile.extend_from_slice(tactile);
                        input.hidden.clear();
                        input.hidden.extend_from_slice(hidden);
                        if replaced {
                            input.student = Some(Box::new(student.clone()));
                        }
                    },
                    forward,
                )?
            }
            None => forward()?,
        }
        actions.copy_from_slice(self.cache.actions());
        if self.student.gru.is_some() {
            let hd = self.student.config.memory_hidden;
            self.hidden.copy_from_slice(self.cache.last_hidden(hd));
        }
        Ok(())
    }

    /// The network.
    pub fn student(&self) -> &Student {
        &self.student
    }
}
