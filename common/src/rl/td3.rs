//! TD3 for PGA-MAP-Elites: twin critics, a shared greedy actor, and policy-gradient
//! improvement of offspring (thesis Section 6.2, Algorithm 6; Fujimoto et al. 2018).
//!
//! One critic step on a minibatch `(s, a, r, s', terminal)` of the replay buffer:
//!
//! * target action `a' = clip(pi'(s') + clip(eps, -c, c), -1, 1)`, `eps ~ N(0, sigma)`
//!   per action component (target policy smoothing);
//! * target `y = r + gamma (1 - terminal) min(Q1'(s', a'), Q2'(s', a'))`;
//! * loss `mean (Q1(s, a) - y)^2 + mean (Q2(s, a) - y)^2`, one Adam step per critic;
//! * every `policy_delay`-th critic step (counting all critic steps of the run from 0,
//!   the steps `j` with `j mod delay = 0`), one step of the greedy actor on
//!   `-mean Q1(s, pi(s))` on the same minibatch, then the soft updates
//!   `theta' <- tau theta + (1 - tau) theta'` of the greedy target and both critic
//!   targets.
//!
//! An offspring is improved from a parent genome by `pg_steps` Adam steps (fresh
//! optimiser state) on `-mean Q1(s, pi(s))`, step `k` on the generation's `k`-th state
//! minibatch (shared by all offspring of the generation, as in QDax); the critic is
//! read-only then, so offspring are independent and can be improved in parallel.
//!
//! Actions inside the learner are in `[-1, 1]` (the `tanh` output of the actor); the
//! replay buffer maps stored actions from the environment's box onto it.

use crate::kernels::linalg;
use crate::rl::nn::{Adam, AdamState, Cache, Mlp, Output, soft_update};
use crate::rl::normal::Gaussian;
use crate::rl::policy::{Init, MlpLayout, PolicyConfig, PolicyError, init_genome};
use crate::rl::replay::{Batch, ReplayBuffer};
use rand::Rng;
use serde::{Deserialize, Serialize};

/// Hyperparameters of the learner (thesis Table A.2).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Td3Config {
    /// Hidden layer widths of both critics (empty: the policy's).
    pub critic_hidden: Vec<usize>,
    /// Critic steps per generation (`N_critic`).
    pub critic_steps: u32,
    /// Gradient steps per policy-gradient offspring (`N_policy`).
    pub pg_steps: u32,
    /// Transitions per minibatch (`N_batch`).
    pub batch_size: u32,
    /// Discount factor `gamma`.
    pub discount: f32,
    /// Critic learning rate.
    pub critic_lr: f32,
    /// Greedy actor learning rate.
    pub greedy_lr: f32,
    /// Learning rate of the offspring's policy-gradient steps.
    pub policy_lr: f32,
    /// Standard deviation of the target policy noise `sigma`.
    pub policy_noise: f32,
    /// Clip of the target policy noise `c`.
    pub noise_clip: f32,
    /// Soft target update rate `tau`.
    pub tau: f32,
    /// Critic steps per greedy actor step.
    pub policy_delay: u32,
    /// Initialisation of both critics (the thesis, eq. 6.19: every entry `N(0, 1)`;
    /// QDax: LeCun-uniform weights, zero biases).
    pub critic_init: Init,
    /// Standard deviation of [`Init::Normal`] for the critics.
    pub critic_init_std: f32,
}

impl Default for Td3Config {
    fn default() -> Self {
        Self {
            critic_hidden: Vec::new(),
            critic_steps: 300,
            pg_steps: 100,
            batch_size: 256,
            discount: 0.99,
            critic_lr: 3e-4,
            greedy_lr: 3e-4,
            policy_lr: 1e-3,
            policy_noise: 0.2,
            noise_clip: 0.5,
            tau: 0.005,
            policy_delay: 2,
            critic_init: Init::LecunUniform,
            critic_init_std: 1.0,
        }
    }
}

/// Errors of the learner.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum Td3Error {
    /// A hyperparameter is out of range.
    #[error("{name} {why}, got {value}")]
    Invalid {
        /// The parameter.
        name: &'static str,
        /// What it must be.
        why: &'static str,
        /// The value given.
        value: f64,
    },
    /// A network shape is invalid.
    #[error(transparent)]
    Layout(#[from] PolicyError),
    /// A genome does not fit the actor.
    #[error("genome has {got} values, the actor has {expected}")]
    GenomeLength {
        /// Parameters of the actor.
        expected: usize,
        /// Values given.
        got: usize,
    },
    /// A checkpoint cannot be decoded.
    #[error("learner checkpoint: {0}")]
    Checkpoint(String),
}

impl Td3Config {
    /// Checks every value.
    pub fn validate(&self) -> Result<(), Td3Error> {
        let positive_int = [
            ("batch_size", self.batch_size),
            ("policy_delay", self.policy_delay),
        ];
        for (name, v) in positive_int {
            if v == 0 {
                return Err(Td3Error::Invalid {
                    name,
                    why: "must be at least 1",
                    value: f64::from(v),
                });
            }
        }
        let unit = [("discount", self.discount), ("tau", self.tau)];
        for (name, v) in unit {
            if !(v.is_finite() && (0.0..=1.0).contains(&v)) {
                return Err(Td3Error::Invalid {
                    name,
                    why: "must be in [0, 1]",
                    value: f64::from(v),
                });
            }
        }
        let non_negative = [
            ("critic_lr", self.critic_lr),
            ("greedy_lr", self.greedy_lr),
            ("policy_lr", self.policy_lr),
            ("policy_noise", self.policy_noise),
            ("noise_clip", self.noise_clip),
        ];
        for (name, v) in non_negative {
            if !(v.is_finite() && v >= 0.0) {
                return Err(Td3Error::Invalid {
                    name,
                    why: "must be finite and non-negative",
                    value: f64::from(v),
                });
            }
        }
        if !(self.critic_init_std.is_finite() && self.critic_init_std > 0.0) {
            return Err(Td3Error::Invalid {
                name: "critic_init_std",
                why: "must be finite and positive",
                value: f64::from(self.critic_init_std),
            });
        }
        if self.critic_hidden.contains(&0) {
            return Err(Td3Error::Invalid {
                name: "critic_hidden",
                why: "widths must be at least 1",
                value: 0.0,
            });
        }
        Ok(())
    }
}

/// Everything the learner needs to continue bit-identically.
#[derive(Debug, Clone, PartialEq)]
pub struct Td3State {
    /// Critic 1.
    pub critic1: Vec<f32>,
    /// Critic 2.
    pub critic2: Vec<f32>,
    /// Target of critic 1.
    pub critic1_target: Vec<f32>,
    /// Target of critic 2.
    pub critic2_target: Vec<f32>,
    /// The greedy actor (a policy genome).
    pub greedy: Vec<f32>,
    /// Its target.
    pub greedy_target: Vec<f32>,
    /// Adam state of critic 1.
    pub critic1_opt: AdamState,
    /// Adam state of critic 2.
    pub critic2_opt: AdamState,
    /// Adam state of the greedy actor.
    pub greedy_opt: AdamState,
    /// Critic steps taken in the run.
    pub critic_steps: u64,
}

/// Figures of one call of [`Td3::train`].
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct TrainStats {
    /// Mean critic loss (sum of both critics' mean squared errors) over the steps.
    pub critic_loss: f64,
    /// Mean `Q1(s, pi_greedy(s))` over the greedy actor steps' minibatches.
    pub mean_q: f64,
    /// Critic steps taken.
    pub critic_steps: u32,
    /// Greedy actor steps taken.
    pub actor_steps: u32,
}

/// Reusable buffers of the policy-gradient step.
#[derive(Debug, Clone, Default)]
pub struct PgScratch {
    pre: Vec<f32>,
    d_q: Vec<f32>,
    d_a: Vec<f32>,
    grad: Vec<f32>,
    actor: Cache,
    critic: Cache,
}

/// The state minibatches of a generation's policy-gradient steps, with critic 1's
/// first-layer pre-activation from each state (shared by every offspring: each step then
/// runs the critic's first layer over the action inputs only, with the same bits as over
/// the whole input).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct PgBatches {
    obs: Vec<f32>,
    pre: Vec<f32>,
    steps: usize,
}

impl PgBatches {
    /// Minibatches held.
    pub fn steps(&self) -> usize {
        self.steps
    }

    /// The states, `steps x batch_size x obs_dim`.
    pub fn obs(&self) -> &[f32] {
        &self.obs
    }
}

/// Reusable buffers of the critic step.
#[derive(Debug, Clone, Default)]
struct TrainScratch {
    batch: Batch,
    next_sa: Vec<f32>,
    y: Vec<f32>,
    d_q: Vec<f32>,
    grad: Vec<f32>,
    cache: Cache,
    pg: PgScratch,
}

/// The learner: networks, optimisers and scratch.
#[derive(Debug, Clone)]
pub struct Td3 {
    config: Td3Config,
    actor: Mlp,
    critic: Mlp,
    state: Td3State,
    scratch: TrainScratch,
}

impl Td3 {
    /// A fresh learner for policies of `actor_layout` (observation -> action).
    ///
    /// Both critics `(s, a) -> R` get `config.critic_hidden` (or the policy's hidden
    /// widths) and weights drawn with `config.critic_init`; the greedy actor is a fresh
    /// policy genome drawn with the policies' `init`.
    /// Targets start as copies. Draw order: critic 1, critic 2, greedy actor.
    pub fn new(
        actor_layout: &MlpLayout,
        config: Td3Config,
        init: &PolicyConfig,
        rng: &mut impl Rng,
    ) -> Result<Self, Td3Error> {
        config.validate()?;
        let (actor, critic) = networks(actor_layout, &config)?;
        let critic_init = PolicyConfig {
            hidden: init.hidden.clone(),
            init: config.critic_init,
            init_std: config.critic_init_std,
        };
        let critic1 = init_genome(critic.layout(), &critic_init, rng);
        let critic2 = init_genome(critic.layout(), &critic_init, rng);
        let greedy = init_genome(actor.layout(), init, rng);
        let state = Td3State {
            critic1_target: critic1.clone(),
            critic2_target: critic2.clone(),
            greedy_target: greedy.clone(),
            critic1_opt: AdamState::new(critic1.len()),
            critic2_opt: AdamState::new(critic2.len()),
            greedy_opt: AdamState::new(greedy.len()),
            critic1,
            critic2,
            greedy,
            critic_steps: 0,
        };
        Ok(Self::assemble(config, actor, critic, state))
    }

    /// A learner continuing from `state` (see [`Td3::to_bytes`]).
    pub fn from_state(
        actor_layout: &MlpLayout,
        config: Td3Config,
        state: Td3State,
    ) -> Result<Self, Td3Error> {
        config.validate()?;
        let (actor, critic) = networks(actor_layout, &config)?;
        let nc = critic.num_params();
        let na = actor.num_params();
        let shapes = [
            ("critic1", state.critic1.len(), nc),
            ("critic2", state.critic2.len(), nc),
            ("critic1_target", state.critic1_target.len(), nc),
            ("critic2_target", state.critic2_target.len(), nc),
            ("greedy", state.greedy.len(), na),
            ("greedy_target", state.greedy_target.len(), na),
            ("critic1 optimiser", state.critic1_opt.m.len(), nc),
            ("critic2 optimiser", state.critic2_opt.m.len(), nc),
            ("greedy optimiser", state.greedy_opt.m.len(), na),
        ];
        for (name, got, want) in shapes {
            if got != want {
                return Err(Td3Error::Checkpoint(format!(
                    "{name} has {got} values, the configured network has {want}"
                )));
            }
        }
        for (name, s) in [
            ("critic1", &state.critic1_opt),
            ("critic2", &state.critic2_opt),
            ("greedy", &state.greedy_opt),
        ] {
            if s.v.len() != s.m.len() {
                return Err(Td3Error::Checkpoint(format!(
                    "{name} optimiser moments differ in length"
                )));
            }
        }
        Ok(Self::assemble(config, actor, critic, state))
    }

    fn assemble(config: Td3Config, actor: Mlp, critic: Mlp, state: Td3State) -> Self {
        Self {
            config,
            actor,
            critic,
            state,
            scratch: TrainScratch::default(),
        }
    }

    /// The hyperparameters.
    pub fn config(&self) -> &Td3Config {
        &self.config
    }

    /// The state (for checkpoints and inspection).
    pub fn state(&self) -> &Td3State {
        &self.state
    }

    /// The greedy actor's genome.
    pub fn greedy(&self) -> &[f32] {
        &self.state.greedy
    }

    /// The critic network shape.
    pub fn critic_network(&self) -> &Mlp {
        &self.critic
    }

    /// The actor network shape.
    pub fn actor_network(&self) -> &Mlp {
        &self.actor
    }

    /// `config.critic_steps` critic steps (with the delayed greedy actor steps) on
    /// minibatches drawn from `buffer` with `rng`. Draw order per critic step: the
    /// minibatch rows, then the target noise row by row, component by component.
    ///
    /// # Panics
    /// If the buffer is empty or its layout does not fit the networks.
    pub fn train(&mut self, buffer: &ReplayBuffer, rng: &mut impl Rng) -> TrainStats {
        let mut stats = TrainStats::default();
        let mut loss_sum = 0.0f64;
        let mut q_sum = 0.0f64;
        let mut normal = Gaussian::new();
        let mut batch = std::mem::take(&mut self.scratch.batch);
        for _ in 0..self.config.critic_steps {
            buffer.sample(self.config.batch_size as usize, rng, &mut batch);
            loss_sum += self.critic_step(&batch, rng, &mut normal);
            if self
                .state
                .critic_steps
                .is_multiple_of(u64::from(self.config.policy_delay))
            {
                q_sum += self.actor_step(&batch.obs);
                stats.actor_steps += 1;
            }
            self.state.critic_steps += 1;
            stats.critic_steps += 1;
        }
        self.scratch.batch = batch;
        if stats.critic_steps > 0 {
            stats.critic_loss = loss_sum / f64::from(stats.critic_steps);
        }
        if stats.actor_steps > 0 {
            stats.mean_q = q_sum / f64::from(stats.actor_steps);
        }
        stats
    }

    /// One critic update of both critics on `batch` (the targets are not moved);
    /// returns the loss before it. Does not count as a step of [`Td3::train`].
    pub fn critic_update(&mut self, batch: &Batch, rng: &mut impl Rng) -> f64 {
        self.critic_step(batch, rng, &mut Gaussian::new())
    }

    fn critic_step(&mut self, batch: &Batch, rng: &mut impl Rng, normal: &mut Gaussian) -> f64 {
        let c = &self.config;
        let st = &mut self.state;
        let s = &mut self.scratch;
        let b = batch.size;
        let (od, ad) = (self.actor.input_dim(), self.actor.output_dim());
        // Target actions with clipped noise.
        let next_a = self
            .actor
            .forward(&st.greedy_target, &batch.next_obs, b, &mut s.pg.actor);
        s.next_sa.resize(b * (od + ad), 0.0);
        linalg::copy_rows_exact(&batch.next_obs, od, &mut s.next_sa, od + ad, od, b);
        for r in 0..b {
            let row = &mut s.next_sa[r * (od + ad)..(r + 1) * (od + ad)];
            for (dst, &a) in row[od..].iter_mut().zip(&next_a[r * ad..(r + 1) * ad]) {
                let eps =
                    (c.policy_noise * normal.sample(rng) as f32).clamp(-c.noise_clip, c.noise_clip);
                *dst = (a + eps).clamp(-1.0, 1.0);
            }
        }
        let target_inputs = TargetInputs {
            next_sa: &s.next_sa,
            rewards: &batch.rewards,
            not_terminal: &batch.not_terminal,
        };
        targets(
            &self.critic,
            [&st.critic1_target, &st.critic2_target],
            &target_inputs,
            c.discount,
            &mut s.cache,
            &mut s.y,
        );
        let mut loss = 0.0;
        for (params, opt) in [
            (&mut st.critic1, &mut st.critic1_opt),
            (&mut st.critic2, &mut st.critic2_opt),
        ] {
            s.grad.resize(params.len(), 0.0);
            loss += critic_loss_grad(
                &self.critic,
                params,
                &batch.obs_action,
                &s.y,
                &mut s.cache,
                &mut s.d_q,
                &mut s.grad,
            );
            opt.step(c.critic_lr, params, &s.grad);
        }
        loss
    }

    /// One greedy actor step on the states `obs`, then the soft target updates;
    /// returns the mean `Q1(s, pi(s))` before the step.
    fn actor_step(&mut self, obs: &[f32]) -> f64 {
        let c = &self.config;
        let st = &mut self.state;
        let s = &mut self.scratch;
        let q = actor_loss_grad(
            &self.actor,
            &self.critic,
            &st.greedy,
            &st.critic1,
            obs,
            None,
            &mut s.pg,
        );
        st.greedy_opt.step(c.greedy_lr, &mut st.greedy, &s.pg.grad);
        soft_update(&mut st.greedy_target, &st.greedy, c.tau);
        soft_update(&mut st.critic1_target, &st.critic1, c.tau);
        soft_update(&mut st.critic2_target, &st.critic2, c.tau);
        -q
    }

    /// The state minibatches of one generation's policy-gradient steps: `pg_steps`
    /// batches of `batch_size` states drawn from `buffer` with `rng`, one after the other,
    /// into `out` (with critic 1's pre-activations, see [`PgBatches`]). As in QDax, every
    /// offspring of the generation takes its `k`-th step on the `k`-th batch.
    ///
    /// # Panics
    /// If the buffer is empty.
    pub fn sample_pg_batches(
        &self,
        buffer: &ReplayBuffer,
        rng: &mut impl Rng,
        out: &mut PgBatches,
    ) {
        let b = self.config.batch_size as usize;
        let od = self.actor.input_dim();
        let mut obs = std::mem::take(&mut out.obs);
        obs.clear();
        obs.reserve(self.config.pg_steps as usize * b * od);
        let mut one = Vec::with_capacity(b * od);
        for _ in 0..self.config.pg_steps {
            buffer.sample_obs(b, rng, &mut one);
            obs.extend_from_slice(&one);
        }
        out.obs = obs;
        self.fill_pre(out);
    }

    /// [`PgBatches`] of given states (`k x batch_size x obs_dim`, `k >= 0` whole
    /// minibatches) against the current critic 1.
    pub fn pg_batches(&self, obs: Vec<f32>) -> Result<PgBatches, Td3Error> {
        let batch_len = self.config.batch_size as usize * self.actor.input_dim();
        if batch_len == 0 || !obs.len().is_multiple_of(batch_len) {
            return Err(Td3Error::Invalid {
                name: "policy-gradient batches",
                why: "must be whole minibatches of batch_size states",
                value: obs.len() as f64,
            });
        }
        let mut out = PgBatches {
            obs,
            ..PgBatches::default()
        };
        self.fill_pre(&mut out);
        Ok(out)
    }

    /// Critic 1's first-layer pre-activations of the states of `batches`.
    fn fill_pre(&self, batches: &mut PgBatches) {
        let b = self.config.batch_size as usize;
        let od = self.actor.input_dim();
        let steps = batches.obs.len() / (b * od).max(1);
        let mut cache = Cache::default();
        let mut one = Vec::new();
        batches.pre.clear();
        for obs in batches.obs.chunks_exact(b * od) {
            self.critic
                .head(&self.state.critic1, obs, od, b, &mut cache, &mut one);
            batches.pre.extend_from_slice(&one);
        }
        batches.steps = steps;
    }

    /// The offspring of `parent` after one policy-gradient step against critic 1 on each
    /// state minibatch of `batches` in turn (see [`Td3::sample_pg_batches`]), with a fresh
    /// Adam of learning rate `policy_lr`.
    pub fn improve(
        &self,
        parent: &[f32],
        batches: &PgBatches,
        scratch: &mut PgScratch,
    ) -> Result<Vec<f32>, Td3Error> {
        let mut one = self.improve_many(&[parent], batches, scratch)?;
        Ok(one.remove(0))
    }

    /// [`Td3::improve`] of several parents: the same offspring, bit for bit, computed
    /// minibatch by minibatch (every parent's step `k`, then step `k + 1`), so that each
    /// minibatch is read from cache by all of them.
    pub fn improve_many(
        &self,
        parents: &[&[f32]],
        batches: &PgBatches,
        scratch: &mut PgScratch,
    ) -> Result<Vec<Vec<f32>>, Td3Error> {
        let n = self.actor.num_params();
        if let Some(bad) = parents.iter().find(|p| p.len() != n) {
            return Err(Td3Error::GenomeLength {
                expected: n,
                got: bad.len(),
            });
        }
        let mut thetas: Vec<Vec<f32>> = parents.iter().map(|p| p.to_vec()).collect();
        let mut adams: Vec<Adam> = parents
            .iter()
            .map(|_| Adam::new(n, self.config.policy_lr))
            .collect();
        for step in 0..batches.steps {
            for (theta, adam) in thetas.iter_mut().zip(&mut adams) {
                self.pg_step(theta, adam, batches, step, scratch);
            }
        }
        Ok(thetas)
    }

    /// One policy-gradient step of the actor `theta` on minibatch `step` of `batches`
    /// against critic 1 with `adam`; returns the actor loss `-mean Q1(s, pi(s))` before
    /// the step.
    ///
    /// # Panics
    /// If `theta` does not fit the actor, or `step` is not a minibatch of `batches`.
    pub fn pg_step(
        &self,
        theta: &mut [f32],
        adam: &mut Adam,
        batches: &PgBatches,
        step: usize,
        scratch: &mut PgScratch,
    ) -> f64 {
        assert!(step < batches.steps, "pg_step: no minibatch {step}");
        let b = self.config.batch_size as usize;
        let obs_len = b * self.actor.input_dim();
        let pre_len = batches.pre.len() / batches.steps;
        let loss = actor_loss_grad(
            &self.actor,
            &self.critic,
            theta,
            &self.state.critic1,
            &batches.obs[step * obs_len..(step + 1) * obs_len],
            Some(&batches.pre[step * pre_len..(step + 1) * pre_len]),
            scratch,
        );
        adam.step(theta, &scratch.grad);
        loss
    }

    /// The checkpoint as bytes: a magic tag, then every vector and optimiser state of
    /// [`Td3State`] in field order (lengths as u64, values as f32, little-endian).
    pub fn to_bytes(&self) -> Vec<u8> {
        let st = &self.state;
        let mut w = Writer(Vec::with_capacity(
            16 + 4 * (10 * st.critic1.len() + 6 * st.greedy.len()),
        ));
        w.0.extend_from_slice(CHECKPOINT_MAGIC);
        for v in [
            &st.critic1,
            &st.critic2,
            &st.critic1_target,
            &st.critic2_target,
            &st.greedy,
            &st.greedy_target,
        ] {
            w.floats(v);
        }
        for o in [&st.critic1_opt, &st.critic2_opt, &st.greedy_opt] {
            w.u64(o.t);
            w.f64(o.beta1_pow);
            w.f64(o.beta2_pow);
            w.floats(&o.m);
            w.floats(&o.v);
        }
        w.u64(st.critic_steps);
        w.0
    }

    /// Decodes a checkpoint of [`Td3::to_bytes`].
    pub fn state_from_bytes(bytes: &[u8]) -> Result<Td3State, Td3Error> {
        let mut r = Reader(bytes);
        if r.take(CHECKPOINT_MAGIC.len())? != CHECKPOINT_MAGIC {
            return Err(Td3Error::Checkpoint(
                "not a learner checkpoint (bad magic)".into(),
            ));
        }
        let mut vectors = Vec::with_capacity(6);
        for _ in 0..6 {
            vectors.push(r.floats()?);
        }
        let mut opts = Vec::with_capacity(3);
        for _ in 0..3 {
            opts.push(AdamState {
                t: r.u64()?,
                beta1_pow: r.f64()?,
                beta2_pow: r.f64()?,
                m: r.floats()?,
                v: r.floats()?,
            });
        }
        let critic_steps = r.u64()?;
        if !r.0.is_empty() {
            return Err(Td3Error::Checkpoint(format!(
                "{} trailing bytes",
                r.0.len()
            )));
        }
        let mut v = vectors.into_iter();
        let mut o = opts.into_iter();
        let mut next = || v.next().unwrap_or_default();
        let (critic1, critic2, critic1_target, critic2_target, greedy, greedy_target) =
            (next(), next(), next(), next(), next(), next());
        let mut next_opt = || o.next().unwrap_or_else(|| AdamState::new(0));
        Ok(Td3State {
            critic1,
            critic2,
            critic1_target,
            critic2_target,
            greedy,
            greedy_target,
            critic1_opt: next_opt(),
            critic2_opt: next_opt(),
            greedy_opt: next_opt(),
            critic_steps,
        })
    }
}

/// Tag of checkpoint format 1.
const CHECKPOINT_MAGIC: &[u8; 8] = b"elTD3v1\0";

/// The actor (`tanh`) and critic (linear, `obs + action -> 1`) networks.
fn networks(actor_layout: &MlpLayout, config: &Td3Config) -> Result<(Mlp, Mlp), Td3Error> {
    let hidden = if config.critic_hidden.is_empty() {
        actor_layout.hidden().to_vec()
    } else {
        config.critic_hidden.clone()
    };
    let critic_layout = MlpLayout::new(actor_layout.input() + actor_layout.output(), &hidden, 1)?;
    Ok((
        Mlp::new(actor_layout.clone(), Output::Tanh),
        Mlp::new(critic_layout, Output::Linear),
    ))
}

/// The inputs of the TD3 target.
struct TargetInputs<'a> {
    /// `(s', a')`, `b x (obs + act)`.
    next_sa: &'a [f32],
    rewards: &'a [f32],
    not_terminal: &'a [f32],
}

/// `y = r + gamma (1 - terminal) min(Q1'(s', a'), Q2'(s', a'))` into `y`.
fn targets(
    critic: &Mlp,
    target_params: [&[f32]; 2],
    inputs: &TargetInputs<'_>,
    discount: f32,
    cache: &mut Cache,
    y: &mut Vec<f32>,
) {
    let b = inputs.rewards.len();
    y.clear();
    y.extend_from_slice(critic.forward(target_params[0], inputs.next_sa, b, cache));
    let q2 = critic.forward(target_params[1], inputs.next_sa, b, cache);
    for (((y, &q2), &r), &nt) in y
        .iter_mut()
        .zip(q2)
        .zip(inputs.rewards)
        .zip(inputs.not_terminal)
    {
        *y = r + discount * nt * y.min(q2);
    }
}

/// The mean squared error `mean (Q(s, a) - y)^2` of one critic and its parameter
/// gradient (into `grad`).
fn critic_loss_grad(
    critic: &Mlp,
    params: &[f32],
    sa: &[f32],
    y: &[f32],
    cache: &mut Cache,
    d_q: &mut Vec<f32>,
    grad: &mut [f32],
) -> f64 {
    let b = y.len();
    let q = critic.forward(params, sa, b, cache);
    d_q.resize(b, 0.0);
    let scale = 2.0 / b as f32;
    let mut loss = 0.0f64;
    for ((d, &q), &y) in d_q.iter_mut().zip(q).zip(y) {
        let e = q - y;
        loss += f64::from(e) * f64::from(e);
        *d = scale * e;
    }
    critic.backward(params, cache, d_q, Some(grad), None);
    loss / b as f64
}

/// The actor loss `-mean Q1(s, pi_theta(s))` and its gradient with respect to `theta`
/// (into `scratch.grad`); the critic is not differentiated in its parameters. `pre` is
/// the critic's first-layer pre-activation from `obs` ([`Mlp::head`]), computed here when
/// not given.
fn actor_loss_grad(
    actor: &Mlp,
    critic: &Mlp,
    theta: &[f32],
    critic_params: &[f32],
    obs: &[f32],
    pre: Option<&[f32]>,
    scratch: &mut PgScratch,
) -> f64 {
    let (od, ad) = (actor.input_dim(), actor.output_dim());
    let b = obs.len() / od;
    let PgScratch {
        pre: own_pre,
        d_q,
        d_a,
        grad,
        actor: actor_cache,
        critic: critic_cache,
    } = scratch;
    let pre = match pre {
        Some(pre) => pre,
        None => {
            critic.head(critic_params, obs, od, b, critic_cache, own_pre);
            own_pre
        }
    };
    let a = actor.forward(theta, obs, b, actor_cache);
    let q = critic.forward_split(critic_params, pre, a, od, b, critic_cache);
    let loss = -q.iter().map(|&v| f64::from(v)).sum::<f64>() / b as f64;
    d_q.clear();
    d_q.resize(b, -1.0 / b as f32);
    d_a.resize(b * ad, 0.0);
    critic.backward(critic_params, critic_cache, d_q, None, Some(d_a));
    grad.resize(theta.len(), 0.0);
    actor.backward(theta, actor_cache, d_a, Some(grad), None);
    loss
}

struct Writer(Vec<u8>);

impl Writer {
    fn u64(&mut self, v: u64) {
        self.0.extend_from_slice(&v.to_le_bytes());
    }
    fn f64(&mut self, v: f64) {
        self.0.extend_from_slice(&v.to_le_bytes());
    }
    fn floats(&mut self, v: &[f32]) {
        self.u64(v.len() as u64);
        crate::codec::extend_with_f32s(&mut self.0, v);
    }
}

struct Reader<'a>(&'a [u8]);

impl<'a> Reader<'a> {
    fn take(&mut self, n: usize) -> Result<&'a [u8], Td3Error> {
        if self.0.len() < n {
            return Err(Td3Error::Checkpoint("truncated".into()));
        }
        let (head, tail) = self.0.split_at(n);
        self.0 = tail;
        Ok(head)
    }
    fn u64(&mut self) -> Result<u64, Td3Error> {
        let mut b = [0u8; 8];
        b.copy_from_slice(self.take(8)?);
        Ok(u64::from_le_bytes(b))
    }
    fn f64(&mut self) -> Result<f64, Td3Error> {
        Ok(f64::from_bits(self.u64()?))
    }
    fn floats(&mut self) -> Result<Vec<f32>, Td3Error> {
        let n = usize::try_from(self.u64()?)
            .ok()
            .filter(|n| n.checked_mul(4).is_some_and(|b| b <= self.0.len()))
            .ok_or_else(|| Td3Error::Checkpoint("vector longer than the checkpoint".into()))?;
        let raw = self.take(n * 4)?;
        crate::codec::bytes_to_f32s(raw)
            .ok_or_else(|| Td3Error::Checkpoint("vector of partial floats".into()))
    }
}

#[cfg(test)]
mod tests;
