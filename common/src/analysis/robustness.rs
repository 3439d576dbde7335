//! Robustness of CartPole policies (thesis Definitions 24 and 25, eq. 6.37): the return
//! of a policy on a grid of modified CartPoles (gravity × pole length), its sum (the
//! robustness score) and the joint robustness of a set of policies (the best return per
//! grid cell, summed).

use super::AnalysisError;
use crate::env::{self, EnvConfig, cart_pole};
use crate::policy::{MlpLayout, Policy, PolicyConfig};
use crate::rollout::{Episode, rollout};
use crate::seed::{self, Stream};
use rayon::prelude::*;

/// The grid of modified CartPoles: every pair of a gravity and a pole half length.
#[derive(Debug, Clone, PartialEq)]
pub struct Grid {
    /// Gravities, m/s² (`env.gravity`), the rows of a profile.
    pub gravity: Vec<f64>,
    /// Pole half lengths, m (`env.pole_half_length`, Gymnasium's `length`), the columns.
    pub pole_half_length: Vec<f64>,
}

impl Grid {
    /// The thesis's 20 × 20 grid: `g_i = 5 i − 2.5`, `l_j = 0.5 j − 0.25` for `i, j = 1 ..
    /// 20` (Definition 24).
    pub fn thesis() -> Self {
        Self {
            gravity: (1..=20).map(|i| 5.0 * f64::from(i) - 2.5).collect(),
            pole_half_length: (1..=20).map(|j| 0.5 * f64::from(j) - 0.25).collect(),
        }
    }

    /// Number of cells.
    pub fn len(&self) -> usize {
        self.gravity.len() * self.pole_half_length.len()
    }

    /// True when the grid has no cell.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }
}

/// How each grid cell is evaluated.
#[derive(Debug, Clone, PartialEq)]
pub struct RobustnessOptions {
    /// Episodes per cell (their mean return is the cell's performance).
    pub episodes: u32,
    /// Episode `e` of every cell and every policy starts from reset seed
    /// `seed::derive(seed, Stream::Episode, [e])`: matched seeds across cells and policies.
    pub seed: u64,
    /// Steps per episode (the thesis's 500).
    pub episode_length: u32,
}

impl Default for RobustnessOptions {
    fn default() -> Self {
        Self {
            episodes: 1,
            seed: 0,
            episode_length: cart_pole::DEFAULT_EPISODE_LENGTH,
        }
    }
}

/// The robustness profile of one policy: its mean return in every cell of a grid.
#[derive(Debug, Clone, PartialEq)]
pub struct Profile {
    /// The grid.
    pub grid: Grid,
    /// `returns[i * grid.pole_half_length.len() + j]`: the mean return at gravity `i` and
    /// pole half length `j`.
    pub returns: Vec<f64>,
}

impl Profile {
    /// The robustness score `rs(π)`, the sum of the returns over the grid (eq. 4.19; at
    /// most 200,000 on the thesis's grid with 500-step episodes).
    pub fn score(&self) -> f64 {
        self.returns.iter().sum()
    }
}

/// The robustness profile of the policy `genome` (an MLP of `policy`'s hidden layers) on
/// `grid`: the CartPole of `base` (its `pole_mass_length` reading and everything but the
/// gravity, the pole length and the episode length) with each cell's physics. Cells run
/// in parallel; the result does not depend on the number of threads.
pub fn profile(
    base: &EnvConfig,
    policy: &PolicyConfig,
    genome: &[f32],
    grid: &Grid,
    options: &RobustnessOptions,
) -> Result<Profile, AnalysisError> {
    if base.name != cart_pole::NAME {
        return Err(AnalysisError::Parameter {
            name: "env.name",
            problem: format!(
                "robustness is defined on `{}`, not on `{}`",
                cart_pole::NAME,
                base.name
            ),
        });
    }
    if options.episodes == 0 {
        return Err(AnalysisError::Parameter {
            name: "episodes",
            problem: "must be at least 1".into(),
        });
    }
    if grid.is_empty() {
        return Err(AnalysisError::Empty {
            what: "robustness grid",
        });
    }
    let cells: Vec<(f64, f64)> = grid
        .gravity
        .iter()
        .flat_map(|&g| grid.pole_half_length.iter().map(move |&l| (g, l)))
        .collect();
    let returns = cells
        .par_iter()
        .map_init(Episode::default, |episode, &(g, l)| {
            let mut config = base.clone();
            config.gravity = Some(g);
            config.pole_half_length = Some(l);
            config.episode_length = Some(options.episode_length);
            cell_return(&config, policy, genome, options, episode)
        })
        .collect::<Result<Vec<f64>, AnalysisError>>()?;
    Ok(Profile {
        grid: grid.clone(),
        returns,
    })
}

/// The mean return of `genome` over the episodes of one cell.
fn cell_return(
    config: &EnvConfig,
    policy: &PolicyConfig,
    genome: &[f32],
    options: &RobustnessOptions,
    episode: &mut Episode,
) -> Result<f64, AnalysisError> {
    let mut env = env::make(config).map_err(|e| AnalysisError::Evaluation(e.to_string()))?;
    let layout = MlpLayout::new(env.obs_dim(), &policy.hidden, env.action_dim())
        .map_err(|e| AnalysisError::Evaluation(e.to_string()))?;
    if genome.len() != layout.num_params() {
        return Err(AnalysisError::Evaluation(format!(
            "the genome has {} values; a policy with hidden layers {:?} on `{}` has {}",
            genome.len(),
            policy.hidden,
            config.name,
            layout.num_params()
        )));
    }
    let mut net = Policy::new(layout, env.action_low(), env.action_high())
        .map_err(|e| AnalysisError::Evaluation(e.to_string()))?;
    let mut total = 0.0;
    for e in 0..options.episodes {
        let reset = seed::derive(options.seed, Stream::Episode, &[u64::from(e)]);
        rollout(env.as_mut(), &mut net, genome, reset, episode)
            .map_err(|e| AnalysisError::Evaluation(e.to_string()))?;
        total += episode.total_reward();
    }
    Ok(total / f64::from(options.episodes))
}

/// The joint robustness score of a set of policies (eq. 6.37): in every cell the best
/// return of any of them, summed. All profiles must be on the same grid.
pub fn joint_robustness(profiles: &[&Profile]) -> Result<f64, AnalysisError> {
    let Some(first) = profiles.first() else {
        return Err(AnalysisError::Empty {
            what: "set of policies",
        });
    };
    if let Some(i) = profiles.iter().position(|p| p.grid != first.grid) {
        return Err(AnalysisError::Parameter {
            name: "profiles",
            problem: format!("profile {i} is on another grid than profile 0"),
        });
    }
    Ok((0..first.returns.len())
        .map(|c| {
            profiles
                .iter()
                .map(|p| p.returns[c])
                .fold(f64::NEG_INFINITY, f64::max)
        })
        .sum())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn cart_pole_config() -> EnvConfig {
        EnvConfig {
            name: cart_pole::NAME.into(),
            pole_mass_length: Some(cart_pole::PoleMassLength::Fixed),
            ..EnvConfig::default()
        }
    }

    /// A linear controller (no hidden layer) pushing towards the pole's lean: balances
    /// the default CartPole for 500 steps.
    fn balancer() -> (PolicyConfig, Vec<f32>) {
        let policy = PolicyConfig {
            hidden: vec![],
            ..PolicyConfig::default()
        };
        // Weights of x, x_dot, theta, theta_dot, then the bias.
        (policy, vec![0.0, 0.5, 10.0, 2.0, 0.0])
    }

    #[test]
    fn the_thesis_grid_has_its_400_cells() {
        let g = Grid::thesis();
        assert_eq!(g.len(), 400);
        assert_eq!(g.gravity[0], 2.5);
        assert_eq!(g.gravity[19], 97.5);
        assert_eq!(g.pole_half_length[0], 0.25);
        assert_eq!(g.pole_half_length[19], 9.75);
    }

    #[test]
    fn a_cell_returns_what_a_rollout_of_that_physics_returns() {
        let (policy, genome) = balancer();
        let grid = Grid {
            gravity: vec![9.8, 40.0],
            pole_half_length: vec![0.5, 3.0, 0.25],
        };
        let options = RobustnessOptions {
            episodes: 2,
            seed: 7,
            ..RobustnessOptions::default()
        };
        let p = profile(&cart_pole_config(), &policy, &genome, &grid, &options).unwrap();
        assert_eq!(p.returns.len(), 6);
        for (i, &g) in grid.gravity.iter().enumerate() {
            for (j, &l) in grid.pole_half_length.iter().enumerate() {
                let mut config = cart_pole_config();
                config.gravity = Some(g);
                config.pole_half_length = Some(l);
                config.episode_length = Some(500);
                let mut env = env::make(&config).unwrap();
                let layout = MlpLayout::new(4, &[], 1).unwrap();
                let mut net = Policy::new(layout, env.action_low(), env.action_high()).unwrap();
                let mut episode = Episode::default();
                let mut sum = 0.0;
                for e in 0..2u64 {
                    let reset = seed::derive(7, Stream::Episode, &[e]);
                    rollout(env.as_mut(), &mut net, &genome, reset, &mut episode).unwrap();
                    sum += episode.total_reward();
                }
                assert_eq!(p.returns[i * 3 + j], sum / 2.0, "cell {i} {j}");
            }
        }
        // The default physics is balanced for the whole episode.
        assert_eq!(p.returns[0], 500.0);
        assert!(p.score() <= 6.0 * 500.0);
    }

    #[test]
    fn profiles_do_not_depend_on_the_thread_count() {
        let (policy, genome) = balancer();
        let grid = Grid::thesis();
        let options = RobustnessOptions::default();
        let run = |threads| {
            rayon::ThreadPoolBuilder::new()
                .num_threads(threads)
                .build()
                .unwrap()
                .install(|| profile(&cart_pole_config(), &policy, &genome, &grid, &options))
                .unwrap()
        };
        let one = run(1);
        assert_eq!(one, run(2));
        assert!(one.score() > 0.0 && one.score() <= 200_000.0);
    }

    #[test]
    fn joint_robustness_takes_the_best_policy_per_cell() {
        let grid = Grid {
            gravity: vec![1.0, 2.0],
            pole_half_length: vec![1.0],
        };
        let a = Profile {
            grid: grid.clone(),
            returns: vec![10.0, 1.0],
        };
        let b = Profile {
            grid: grid.clone(),
            returns: vec![3.0, 7.0],
        };
        assert_eq!(joint_robustness(&[&a, &b]).unwrap(), 17.0);
        assert_eq!(joint_robustness(&[&a]).unwrap(), a.score());
        assert!(joint_robustness(&[]).is_err());
        let other = Profile {
            grid: Grid::thesis(),
            returns: vec![0.0; 400],
        };
        let e = joint_robustness(&[&a, &other]).unwrap_err();
        assert!(e.to_string().contains("profile 1"), "{e}");
    }

    #[test]
    fn bad_requests_name_what_is_wrong() {
        let (policy, genome) = balancer();
        let grid = Grid::thesis();
        let mut maze = cart_pole_config();
        maze.name = "point_maze".into();
        let e = profile(
            &maze,
            &policy,
            &genome,
            &grid,
            &RobustnessOptions::default(),
        )
        .unwrap_err();
        assert!(e.to_string().contains("point_maze"), "{e}");
        let e = profile(
            &cart_pole_config(),
            &policy,
            &genome[..3],
            &grid,
            &RobustnessOptions::default(),
        )
        .unwrap_err();
        assert!(e.to_string().contains("3 values"), "{e}");
        let zero = RobustnessOptions {
            episodes: 0,
            ..RobustnessOptions::default()
        };
        let e = profile(&cart_pole_config(), &policy, &genome, &grid, &zero).unwrap_err();
        assert!(e.to_string().contains("episodes"), "{e}");
    }
}
