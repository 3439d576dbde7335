//! Rollout: one episode of a policy in an environment, recorded into reusable buffers.

use crate::env::Environment;
use crate::rl::policy::{Policy, PolicyError};

/// A recorded episode of `len()` steps.
///
/// Step `t` is the transition `(obs_t, a_t, r_t, done_t)` where `obs_t` is the observation
/// the action `a_t` was taken in. Buffers are flat and row-major:
///
/// * `observations`: `len() * obs_dim` values, row `t` is `obs_t`;
/// * `actions`: `len() * action_dim` values, row `t` is `a_t`;
/// * `rewards`, `dones`: `len()` values each;
/// * `feet_contact`: `(len() + 1) * feet` values, row `t` the ground contact of each foot
///   in state `s_t` (1.0 touching, 0.0 not; see [`Environment::feet_contact`]), like the
///   observations: row 0 as reported after the reset, row `t + 1` after step `t`; empty
///   for environments without feet (`feet == 0`);
/// * `final_observation`: `obs_dim` values, the observation after the last step, so that
///   the next observation of step `t` is row `t + 1` of `observations`, or
///   `final_observation` for the last step.
///
/// Only the last step can have `done` set.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Episode {
    /// Observation length.
    pub obs_dim: usize,
    /// Action length.
    pub action_dim: usize,
    /// Number of feet whose contacts are recorded, [`Environment::feet`].
    pub feet: usize,
    /// Observations the actions were taken in, `[len][obs_dim]`.
    pub observations: Vec<f32>,
    /// Actions, `[len][action_dim]`.
    pub actions: Vec<f32>,
    /// Rewards, `[len]`.
    pub rewards: Vec<f32>,
    /// Done flags, `[len]`.
    pub dones: Vec<bool>,
    /// Foot contacts after the reset and after each step, `[len + 1][feet]`.
    pub feet_contact: Vec<f32>,
    /// Observation after the last step, `[obs_dim]`.
    pub final_observation: Vec<f32>,
    /// The environment's position after the last step, if it has one.
    pub final_position: Option<[f32; 2]>,
    /// The environment's position in the state the last action was taken in, `s_{len-1}`
    /// (after the reset for a one-step episode), if it has one; `None` for an empty
    /// episode. QDax's final-xy descriptor reads this one (see
    /// [`crate::qd::descriptor`]).
    pub last_step_position: Option<[f32; 2]>,
    /// Whether the episode ended in the goal, for environments with a goal.
    pub reached_goal: Option<bool>,
}

impl Episode {
    /// Number of recorded steps.
    pub fn len(&self) -> usize {
        self.rewards.len()
    }

    /// True when no step was recorded.
    pub fn is_empty(&self) -> bool {
        self.rewards.is_empty()
    }

    /// `obs_t`.
    pub fn observation(&self, t: usize) -> &[f32] {
        &self.observations[t * self.obs_dim..(t + 1) * self.obs_dim]
    }

    /// `a_t`.
    pub fn action(&self, t: usize) -> &[f32] {
        &self.actions[t * self.action_dim..(t + 1) * self.action_dim]
    }

    /// `obs_{t+1}`, the observation after step `t`.
    pub fn next_observation(&self, t: usize) -> &[f32] {
        if t + 1 == self.len() {
            &self.final_observation
        } else {
            self.observation(t + 1)
        }
    }

    /// Foot contacts in state `s_t`, `feet` values: after the reset for `t = 0`, after
    /// step `t - 1` otherwise; `t` ranges over `0..=len()`.
    pub fn feet_contact(&self, t: usize) -> &[f32] {
        &self.feet_contact[t * self.feet..(t + 1) * self.feet]
    }

    /// Undiscounted return, summed in `f64` in step order.
    pub fn total_reward(&self) -> f64 {
        self.rewards.iter().map(|&r| f64::from(r)).sum()
    }

    /// Empties the buffers (keeping their capacity) for an episode of the given shapes.
    fn clear(&mut self, obs_dim: usize, action_dim: usize, feet: usize, capacity: usize) {
        self.obs_dim = obs_dim;
        self.action_dim = action_dim;
        self.feet = feet;
        self.observations.clear();
        self.actions.clear();
        self.rewards.clear();
        self.dones.clear();
        self.feet_contact.clear();
        self.final_observation.clear();
        self.final_position = None;
        self.last_step_position = None;
        self.reached_goal = None;
        self.observations.reserve((capacity + 1) * obs_dim);
        self.actions.reserve(capacity * action_dim);
        self.rewards.reserve(capacity);
        self.dones.reserve(capacity);
        self.feet_contact.reserve((capacity + 1) * feet);
    }
}

/// Plays one episode of `genome` in `env` from reset seed `seed`, into `episode`.
///
/// `obs_0 = reset(seed)`; then for `t` in `0..episode_length`: `a_t = policy(obs_t)`,
/// `(obs_{t+1}, r_t, done_t) = step(a_t)`, and the episode stops after a done step.
/// `episode`'s buffers are reused: once they have grown to the episode length, a rollout
/// does not allocate.
pub fn rollout(
    env: &mut dyn Environment,
    policy: &mut Policy,
    genome: &[f32],
    seed: u64,
    episode: &mut Episode,
) -> Result<(), PolicyError> {
    let od = env.obs_dim();
    let ad = env.action_dim();
    let layout = policy.layout();
    if layout.input() != od {
        return Err(PolicyError::ObservationLength {
            expected: layout.input(),
            got: od,
        });
    }
    if layout.output() != ad {
        return Err(PolicyError::ActionLength {
            expected: layout.output(),
            got: ad,
        });
    }
    policy.set_genome(genome)?;
    let length = env.episode_length() as usize;
    play(env, seed, length, episode, |_, obs, action| {
        policy.act(obs, action)
    })
}

/// Replays the fixed action sequence `actions` open loop in `env` from reset seed `seed`,
/// into `episode`.
///
/// `actions` holds rows of `action_dim` values, row `t` being applied at step `t` as it is;
/// a trailing partial row is never applied. The episode stops after a done step, after the
/// last row, or at the episode length, whichever comes first.
pub fn rollout_actions(
    env: &mut dyn Environment,
    actions: &[f32],
    seed: u64,
    episode: &mut Episode,
) {
    let ad = env.action_dim();
    let rows = actions.len().checked_div(ad).unwrap_or(0);
    let length = rows.min(env.episode_length() as usize);
    let played: Result<(), std::convert::Infallible> =
        play(env, seed, length, episode, |t, _, action| {
            action.copy_from_slice(&actions[t * ad..(t + 1) * ad]);
            Ok(())
        });
    let Ok(()) = played;
}

/// The episode loop shared by [`rollout`] and [`rollout_actions`]: at most `max_steps`
/// steps, `act(t, obs_t, a_t)` writing each action before it is applied.
fn play<E>(
    env: &mut dyn Environment,
    seed: u64,
    max_steps: usize,
    episode: &mut Episode,
    mut act: impl FnMut(usize, &[f32], &mut [f32]) -> Result<(), E>,
) -> Result<(), E> {
    let od = env.obs_dim();
    let ad = env.action_dim();
    let feet = env.feet();
    episode.clear(od, ad, feet, max_steps);
    episode.observations.resize(od, 0.0);
    env.reset(seed, &mut episode.observations[..od]);
    if feet > 0 {
        episode.feet_contact.resize(feet, 0.0);
        env.feet_contact(&mut episode.feet_contact[..feet]);
    }
    // The position in the state the next action is taken in.
    let mut position = env.position();
    for t in 0..max_steps {
        episode.last_step_position = position;
        episode.actions.resize((t + 1) * ad, 0.0);
        let action = &mut episode.actions[t * ad..];
        act(t, &episode.observations[t * od..], action)?;
        episode.observations.resize((t + 2) * od, 0.0);
        let next = &mut episode.observations[(t + 1) * od..];
        let step = env.step(&episode.actions[t * ad..], next);
        episode.rewards.push(step.reward);
        episode.dones.push(step.done);
        if feet > 0 {
            episode.feet_contact.resize((t + 2) * feet, 0.0);
            env.feet_contact(&mut episode.feet_contact[(t + 1) * feet..]);
        }
        position = env.position();
        if step.done {
            break;
        }
    }
    let steps = episode.rewards.len();
    episode
        .final_observation
        .extend_from_slice(&episode.observations[steps * od..]);
    episode.observations.truncate(steps * od);
    episode.final_position = position;
    episode.reached_goal = env.reached_goal();
    Ok(())
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use crate::env::{EnvConfig, Interface, make};
    use crate::rl::policy::{MlpLayout, PolicyConfig, init_genome};
    use crate::seed;

    fn setup() -> (Box<dyn Environment>, Policy, Vec<f32>) {
        let env = make(&EnvConfig::default()).unwrap();
        let layout = MlpLayout::new(2, &[16, 16], 2).unwrap();
        let genome = init_genome(&layout, &PolicyConfig::default(), &mut seed::rng(5));
        let policy = Policy::new(layout, env.action_low(), env.action_high()).unwrap();
        (env, policy, genome)
    }

    #[test]
    fn records_consistent_transitions() {
        let (mut env, mut policy, genome) = setup();
        let mut ep = Episode::default();
        rollout(env.as_mut(), &mut policy, &genome, 9, &mut ep).unwrap();
        assert!(!ep.is_empty() && ep.len() <= 200);
        assert_eq!(ep.observations.len(), ep.len() * 2);
        assert_eq!(ep.actions.len(), ep.len() * 2);
        assert_eq!(ep.dones.len(), ep.len());
        assert!(ep.dones[..ep.len() - 1].iter().all(|d| !d));
        assert_eq!(
            ep.final_position.map(|p| p.to_vec()),
            Some(ep.final_observation.clone())
        );
        // Replaying the recorded actions reproduces the observations.
        let mut obs = [0.0f32; 2];
        env.reset(9, &mut obs);
        for t in 0..ep.len() {
            assert_eq!(ep.observation(t), obs);
            let s = env.step(ep.action(t), &mut obs);
            assert_eq!(s.reward, ep.rewards[t]);
            assert_eq!(ep.next_observation(t), obs);
        }
        let mut again = Episode::default();
        rollout(env.as_mut(), &mut policy, &genome, 9, &mut again).unwrap();
        assert_eq!(ep, again);
    }

    /// Moves along a line; done once the position reaches 3.
    struct Line {
        x: f32,
    }

    impl Environment for Line {
        fn interface(&self) -> Interface<'_> {
            Interface::new("line", 1, &[-1.0], &[1.0], 10)
        }
        fn reset(&mut self, _seed: u64, obs: &mut [f32]) {
            self.x = 0.0;
            obs[0] = 0.0;
        }
        fn step(&mut self, action: &[f32], obs: &mut [f32]) -> crate::env::Step {
            self.x += action[0];
            obs[0] = self.x;
            crate::env::Step {
                reward: 1.0,
                done: self.x >= 3.0,
            }
        }
        fn min_reward_per_step(&self) -> f32 {
            1.0
        }
        fn reached_goal(&self) -> Option<bool> {
            Some(self.x >= 3.0)
        }
    }

    /// Two feet, each touching the ground after a step exactly when its action coordinate
    /// is positive, and after a reset as `reset_contact` says; the observation counts the
    /// steps, and the episode ends when the count reaches `done_at`. No goal, no position.
    pub(crate) struct Feet {
        pub(crate) done_at: u32,
        /// The contacts reported after a reset; none by default, like the Rapier robots.
        pub(crate) reset_contact: [f32; 2],
        steps: u32,
        contact: [f32; 2],
    }

    impl Feet {
        /// A fresh environment whose episodes end after `done_at` steps (or at 10).
        pub(crate) fn new(done_at: u32) -> Self {
            Self {
                done_at,
                reset_contact: [0.0; 2],
                steps: 0,
                contact: [0.0; 2],
            }
        }

        /// Actions that give foot `i` the contacts `contacts[i]`, one flag per step.
        pub(crate) fn actions(contacts: [&[bool]; 2]) -> Vec<f32> {
            assert_eq!(contacts[0].len(), contacts[1].len());
            let sign = |c: bool| if c { 1.0 } else { -1.0 };
            contacts[0]
                .iter()
                .zip(contacts[1])
                .flat_map(|(&a, &b)| [sign(a), sign(b)])
                .collect()
        }
    }

    impl Environment for Feet {
        fn interface(&self) -> Interface<'_> {
            Interface::new("feet", 1, &[-1.0, -1.0], &[1.0, 1.0], 10)
        }
        fn reset(&mut self, _seed: u64, obs: &mut [f32]) {
            self.steps = 0;
            self.contact = self.reset_contact;
            obs[0] = 0.0;
        }
        fn step(&mut self, action: &[f32], obs: &mut [f32]) -> crate::env::Step {
            self.steps += 1;
            for (c, &a) in self.contact.iter_mut().zip(action) {
                *c = if a > 0.0 { 1.0 } else { 0.0 };
            }
            obs[0] = self.steps as f32;
            crate::env::Step {
                reward: 0.0,
                done: self.steps >= self.done_at,
            }
        }
        fn min_reward_per_step(&self) -> f32 {
            0.0
        }
        fn feet(&self) -> usize {
            2
        }
        fn feet_contact(&self, out: &mut [f32]) {
            out.copy_from_slice(&self.contact);
        }
    }

    #[test]
    fn records_feet_contacts_in_every_state_without_reallocating() {
        let mut env = Feet::new(u32::MAX);
        let mut ep = Episode::default();
        let (f, t) = (false, true);
        let actions = Feet::actions([&[t, f, t, t], &[f, f, t, f]]);
        rollout_actions(&mut env, &actions, 0, &mut ep);
        assert_eq!(ep.feet, 2);
        assert_eq!(ep.len(), 4);
        // Row 0 after the reset, then one row after each step.
        assert_eq!(
            ep.feet_contact,
            [0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0, 1.0, 1.0, 0.0]
        );
        assert_eq!(ep.feet_contact(0), [0.0, 0.0]);
        assert_eq!(ep.feet_contact(3), [1.0, 1.0]);
        assert_eq!(ep.feet_contact(4), [1.0, 0.0]);
        // The reset row is what the environment reports after its reset.
        env.reset_contact = [1.0, 0.0];
        rollout_actions(&mut env, &actions, 0, &mut ep);
        assert_eq!(ep.feet_contact(0), [1.0, 0.0]);
        assert_eq!(ep.feet_contact(1), [1.0, 0.0]);
        env.reset_contact = [0.0; 2];
        // Stops with the done step, whose contacts are recorded.
        let mut short = Feet::new(2);
        rollout_actions(&mut short, &actions, 0, &mut ep);
        assert_eq!(ep.feet_contact, [0.0, 0.0, 1.0, 0.0, 0.0, 0.0]);
        // An empty episode records the reset row only.
        rollout_actions(&mut env, &[], 0, &mut ep);
        assert_eq!(ep.feet_contact, [0.0, 0.0]);
        // A full-length episode reserves every row up front: replaying it reuses the
        // buffer.
        let full = Feet::actions([&[t; 10], &[f; 10]]);
        rollout_actions(&mut env, &full, 0, &mut ep);
        let (ptr, cap) = (ep.feet_contact.as_ptr(), ep.feet_contact.capacity());
        rollout_actions(&mut env, &full, 0, &mut ep);
        assert_eq!(ep.feet_contact.len(), 22);
        assert_eq!(
            (ep.feet_contact.as_ptr(), ep.feet_contact.capacity()),
            (ptr, cap)
        );
        // The closed-loop rollout records them the same way.
        let layout = MlpLayout::new(1, &[], 2).unwrap();
        let mut policy = Policy::new(layout, &[-1.0; 2], &[1.0; 2]).unwrap();
        // Biases +100 and -100: foot 0 always down, foot 1 always up.
        rollout(
            &mut env,
            &mut policy,
            &[0.0, 0.0, 100.0, -100.0],
            0,
            &mut ep,
        )
        .unwrap();
        let mut expected = vec![0.0, 0.0];
        expected.extend([1.0, 0.0].repeat(10));
        assert_eq!(ep.feet_contact, expected);
        // An environment without feet records none.
        let mut line = Line { x: 0.0 };
        rollout_actions(&mut line, &[1.0, 1.0], 0, &mut ep);
        assert_eq!(ep.feet, 0);
        assert!(ep.feet_contact.is_empty());
    }

    /// Walks in the plane by its actions from `(0.5, 0)`; the observation is the position
    /// and the episode ends when the position's `x` exceeds `done_beyond`.
    pub(crate) struct Walk {
        pub(crate) done_beyond: f32,
        position: [f32; 2],
    }

    impl Walk {
        /// A fresh walk ending beyond `done_beyond` (or after 10 steps).
        pub(crate) fn new(done_beyond: f32) -> Self {
            Self {
                done_beyond,
                position: [0.5, 0.0],
            }
        }
    }

    impl Environment for Walk {
        fn interface(&self) -> Interface<'_> {
            Interface::new("walk", 2, &[-10.0, -10.0], &[10.0, 10.0], 10)
        }
        fn reset(&mut self, _seed: u64, obs: &mut [f32]) {
            self.position = [0.5, 0.0];
            obs.copy_from_slice(&self.position);
        }
        fn step(&mut self, action: &[f32], obs: &mut [f32]) -> crate::env::Step {
            for (p, &a) in self.position.iter_mut().zip(action) {
                *p += a;
            }
            obs.copy_from_slice(&self.position);
            crate::env::Step {
                reward: 0.0,
                done: self.position[0] > self.done_beyond,
            }
        }
        fn min_reward_per_step(&self) -> f32 {
            0.0
        }
        fn position(&self) -> Option<[f32; 2]> {
            Some(self.position)
        }
        /// `[0, 1] × [-1, 1]`.
        fn position_bounds(&self) -> Option<([f32; 2], [f32; 2])> {
            Some(([0.0, -1.0], [1.0, 1.0]))
        }
    }

    #[test]
    fn records_the_position_before_and_after_the_last_step() {
        let mut env = Walk::new(f32::INFINITY);
        let mut ep = Episode::default();
        rollout_actions(&mut env, &[0.25, 0.5, 1.0, -2.0], 0, &mut ep);
        assert_eq!(ep.len(), 2);
        assert_eq!(ep.last_step_position, Some([0.75, 0.5]));
        assert_eq!(ep.final_position, Some([1.75, -1.5]));
        // One step: the reset position.
        rollout_actions(&mut env, &[3.0, 0.0], 0, &mut ep);
        assert_eq!(ep.last_step_position, Some([0.5, 0.0]));
        assert_eq!(ep.final_position, Some([3.5, 0.0]));
        // Ended by termination: the position the terminating step was taken from.
        let mut done = Walk::new(1.0);
        rollout_actions(&mut done, &[0.25, 0.0, 0.5, 0.0, 1.0, 0.0], 0, &mut ep);
        assert_eq!(ep.dones, [false, true]);
        assert_eq!(ep.last_step_position, Some([0.75, 0.0]));
        assert_eq!(ep.final_position, Some([1.25, 0.0]));
        // No step: no position before one.
        rollout_actions(&mut env, &[], 0, &mut ep);
        assert_eq!(ep.last_step_position, None);
        assert_eq!(ep.final_position, Some([0.5, 0.0]));
        // Environments without a position have neither.
        rollout_actions(&mut Line { x: 0.0 }, &[1.0], 0, &mut ep);
        assert_eq!((ep.last_step_position, ep.final_position), (None, None));
    }

    #[test]
    fn stops_after_done() {
        let mut env = Line { x: 0.0 };
        let layout = MlpLayout::new(1, &[], 1).unwrap();
        let mut policy = Policy::new(layout, &[-1.0], &[1.0]).unwrap();
        let mut ep = Episode::default();
        // tanh(100) rounds to 1: one unit per step, done at the third step.
        rollout(&mut env, &mut policy, &[0.0, 100.0], 0, &mut ep).unwrap();
        assert_eq!(ep.len(), 3);
        assert_eq!(ep.dones, [false, false, true]);
        assert_eq!(ep.observations, [0.0, 1.0, 2.0]);
        assert_eq!(ep.final_observation, [3.0]);
        assert_eq!(ep.total_reward(), 3.0);
        assert_eq!(ep.reached_goal, Some(true));
        assert_eq!(ep.final_position, None);
        // Standing still runs to the episode length.
        rollout(&mut env, &mut policy, &[0.0, 0.0], 0, &mut ep).unwrap();
        assert_eq!(ep.len(), 10);
        assert_eq!(ep.reached_goal, Some(false));
    }

    #[test]
    fn replays_actions_until_done_or_the_sequence_ends() {
        let mut env = Line { x: 0.0 };
        let mut ep = Episode::default();
        rollout_actions(&mut env, &[1.0, 0.5, 1.5, 1.0, 1.0], 0, &mut ep);
        assert_eq!(ep.actions, [1.0, 0.5, 1.5]);
        assert_eq!(ep.dones, [false, false, true]);
        assert_eq!(ep.observations, [0.0, 1.0, 1.5]);
        assert_eq!(ep.final_observation, [3.0]);
        rollout_actions(&mut env, &[0.25, 0.25], 0, &mut ep);
        assert_eq!(ep.len(), 2);
        assert_eq!(ep.final_observation, [0.5]);
        assert_eq!(ep.reached_goal, Some(false));
        // Longer than the episode: cut at the episode length.
        rollout_actions(&mut env, &[0.0; 25], 0, &mut ep);
        assert_eq!(ep.len(), 10);
        rollout_actions(&mut env, &[], 0, &mut ep);
        assert!(ep.is_empty());
        assert_eq!(ep.final_observation, [0.0]);
    }

    #[test]
    fn replaying_a_policys_actions_reproduces_its_episode() {
        let (mut env, mut policy, genome) = setup();
        let mut closed = Episode::default();
        rollout(env.as_mut(), &mut policy, &genome, 3, &mut closed).unwrap();
        let mut open = Episode::default();
        // A trailing partial row is not applied.
        let mut actions = closed.actions.clone();
        actions.push(0.5);
        rollout_actions(env.as_mut(), &actions, 3, &mut open);
        assert_eq!(open, closed);
    }

    #[test]
    fn rejects_mismatched_policy() {
        let (mut env, _, _) = setup();
        let layout = MlpLayout::new(3, &[4], 2).unwrap();
        let genome = vec![0.0; layout.num_params()];
        let mut policy = Policy::new(layout, &[-1.0; 2], &[1.0; 2]).unwrap();
        let mut ep = Episode::default();
        assert!(rollout(env.as_mut(), &mut policy, &genome, 0, &mut ep).is_err());
    }
}
