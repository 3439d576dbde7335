//! `[pga]`: policy-gradient assistance, the learner's hyperparameters among its keys.

use super::ConfigError;
use elites_common::policy::Init;
use elites_common::td3::{Td3Config, Td3Error};
use serde::{Deserialize, Serialize};

/// Policy-gradient assistance: replay buffer, TD3 twin critics and greedy actor at the
/// coordinator, policy-gradient offspring (thesis Algorithm 6, Table A.2).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PgaConfig {
    /// Turns PGA-MAP-Elites on; off, the run is CVT-MAP-Elites with Iso+LineDD only.
    pub enabled: bool,
    /// Share of each generation's offspring made by the policy-gradient emitter (the
    /// greedy actor included): `round(pg_ratio * batch_size)`, the rest Iso+LineDD.
    pub pg_ratio: f64,
    /// Replay buffer capacity in transitions (`N_buff`).
    pub replay_capacity: usize,
    /// Hidden widths of both critics (empty: the policy's, as in the thesis).
    pub critic_hidden: Vec<usize>,
    /// Critic steps per generation (`N_critic`).
    pub critic_steps: u32,
    /// Policy-gradient steps per offspring (`N_policy`).
    pub pg_steps: u32,
    /// Transitions per minibatch (`N_batch`).
    pub batch_size: u32,
    /// Discount factor.
    pub discount: f32,
    /// Critic learning rate.
    pub critic_lr: f32,
    /// Greedy actor learning rate.
    pub greedy_lr: f32,
    /// Learning rate of the offspring's policy-gradient steps.
    pub policy_lr: f32,
    /// Target policy noise standard deviation.
    pub policy_noise: f32,
    /// Target policy noise clip.
    pub noise_clip: f32,
    /// Soft target update rate.
    pub tau: f32,
    /// Critic steps per greedy actor step.
    pub policy_delay: u32,
    /// Initialisation of both critics.
    pub critic_init: Init,
    /// Standard deviation of a normal critic initialisation.
    pub critic_init_std: f32,
    /// Learner threads for the policy-gradient offspring (0: one per core). Results do
    /// not depend on it.
    pub threads: usize,
}

impl Default for PgaConfig {
    fn default() -> Self {
        let t = Td3Config::default();
        Self {
            enabled: false,
            pg_ratio: 0.5,
            replay_capacity: 1_000_000,
            critic_hidden: t.critic_hidden,
            critic_steps: t.critic_steps,
            pg_steps: t.pg_steps,
            batch_size: t.batch_size,
            discount: t.discount,
            critic_lr: t.critic_lr,
            greedy_lr: t.greedy_lr,
            policy_lr: t.policy_lr,
            policy_noise: t.policy_noise,
            noise_clip: t.noise_clip,
            tau: t.tau,
            policy_delay: t.policy_delay,
            critic_init: t.critic_init,
            critic_init_std: t.critic_init_std,
            threads: 0,
        }
    }
}

impl PgaConfig {
    /// The learner's hyperparameters.
    pub fn td3(&self) -> Td3Config {
        Td3Config {
            critic_hidden: self.critic_hidden.clone(),
            critic_steps: self.critic_steps,
            pg_steps: self.pg_steps,
            batch_size: self.batch_size,
            discount: self.discount,
            critic_lr: self.critic_lr,
            greedy_lr: self.greedy_lr,
            policy_lr: self.policy_lr,
            policy_noise: self.policy_noise,
            noise_clip: self.noise_clip,
            tau: self.tau,
            policy_delay: self.policy_delay,
            critic_init: self.critic_init,
            critic_init_std: self.critic_init_std,
        }
    }

    /// Offspring of a generation of `batch_size` made by the policy-gradient emitter,
    /// the greedy actor included.
    pub fn pg_offspring(&self, batch_size: usize) -> usize {
        if !self.enabled {
            return 0;
        }
        ((self.pg_ratio * batch_size as f64).round() as usize).min(batch_size)
    }

    pub(super) fn validate(&self) -> Result<(), ConfigError> {
        if !(self.pg_ratio.is_finite() && (0.0..=1.0).contains(&self.pg_ratio)) {
            return Err(ConfigError::key("pga.pg_ratio", "must be in [0, 1]"));
        }
        if self.replay_capacity == 0 {
            return Err(ConfigError::key(
                "pga.replay_capacity",
                "must be at least 1",
            ));
        }
        self.td3().validate().map_err(|e| match e {
            Td3Error::Invalid { name, .. } => {
                ConfigError::key(&format!("pga.{name}"), e.to_string())
            }
            other => ConfigError::key("pga", other.to_string()),
        })
    }
}
