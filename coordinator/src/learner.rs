//! The policy-gradient learner of PGA-MAP-Elites: replay buffer, TD3 twin critics and
//! greedy actor, on a thread of its own, off the async runtime.
//!
//! Per generation `g`, in the order of thesis Algorithm 6 (QDax differs: it trains in
//! `state_update` after `tell`, so its generation 1 is emitted from an untrained critic):
//!
//! 1. for `g >= 1`, [`LearnerCore::emit`] first trains the critics and the greedy actor
//!    for `critic_steps` steps on the buffer (which holds every transition of
//!    generations `0..g`), then improves one copy of each given parent by `pg_steps`
//!    policy-gradient steps, in parallel on the learner's thread pool;
//! 2. the generation's genomes are the improved offspring, then the greedy actor, then
//!    the Iso+LineDD offspring; workers evaluate them and return their transitions;
//! 3. [`LearnerCore::tell`] appends the generation's transitions to the buffer in task
//!    order and produces what is committed with the generation: the learner checkpoint
//!    and the new rows as one replay chunk.
//!
//! Random streams: training of generation `g` draws from
//! `derive(seed, Learner, [TRAIN, g])`, the state minibatches of generation `g`'s
//! policy-gradient steps (shared by its offspring, as in QDax) from
//! `derive(seed, Learner, [OFFSPRING, g])`, and the networks are initialised from
//! `derive(seed, Learner, [INIT])`. The offspring do not share mutable state, so the
//! result does not depend on the number of learner threads or on their timing.

use crate::config::RunConfig;
use crate::storage::{LearnerCommit, LearnerRecord, ReplayChunk};
use elites_common::env;
use elites_common::policy::MlpLayout;
use elites_common::replay::{ReplayBuffer, ReplayError};
use elites_common::seed::{self, Stream};
use elites_common::td3::{PgBatches, PgScratch, Td3, Td3Error, TrainStats};
use elites_common::transition::TransitionLayout;
use rayon::prelude::*;
use std::sync::{Arc, mpsc};
use std::thread::JoinHandle;
use tokio::sync::oneshot;

/// Learner stream path: network initialisation.
pub const INIT: u64 = 0;
/// Learner stream path: critic and greedy actor training of a generation.
pub const TRAIN: u64 = 1;
/// Learner stream path: the state minibatches of a generation's policy-gradient steps.
pub const OFFSPRING: u64 = 2;
/// Learner stream path: the parents of a generation's policy-gradient offspring.
pub const PARENTS: u64 = 3;

/// Errors of the learner.
#[derive(Debug, thiserror::Error)]
pub enum LearnerError {
    /// The configuration or a checkpoint does not fit.
    #[error("learner: {0}")]
    Td3(#[from] Td3Error),
    /// The replay buffer refused rows.
    #[error("replay buffer: {0}")]
    Replay(#[from] ReplayError),
    /// The stored learner does not match the run.
    #[error("stored learner of the run is unusable: {0}")]
    Stored(String),
    /// The environment could not be built.
    #[error("learner setup: {0}")]
    Env(#[from] elites_common::env::EnvError),
    /// The policy layout does not fit the environment.
    #[error("learner setup: {0}")]
    Spec(#[from] elites_common::evaluation::EvalError),
    /// The learner's thread pool could not be started.
    #[error("cannot start the learner threads: {0}")]
    Pool(#[from] rayon::ThreadPoolBuildError),
    /// The learner's thread could not be started.
    #[error("cannot start the learner thread: {0}")]
    Thread(#[source] std::io::Error),
    /// The learner thread is gone.
    #[error("the learner thread stopped unexpectedly")]
    Gone,
}

/// What the learner made for a generation.
#[derive(Debug, Clone)]
pub struct Emitted {
    /// Policy-gradient offspring, one per parent, in parent order.
    pub offspring: Vec<Arc<[f32]>>,
    /// The greedy actor after training.
    pub greedy: Arc<[f32]>,
    /// Figures of the training (all zero when it did not train).
    pub stats: TrainStats,
}

/// What the learner hands to the commit of a generation.
#[derive(Debug, Clone)]
pub struct Told {
    /// Checkpoint and new replay rows.
    pub commit: LearnerCommit,
    /// Rows in the buffer.
    pub replay_size: u64,
    /// Critic steps of the run so far.
    pub critic_steps: u64,
}

/// The learner's state and thread pool; used directly by benches, through
/// [`Learner`] by the driver.
pub struct LearnerCore {
    seed: u64,
    td3: Td3,
    buffer: ReplayBuffer,
    pool: rayon::ThreadPool,
}

impl std::fmt::Debug for LearnerCore {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("LearnerCore")
            .field("replay_len", &self.buffer.len())
            .field("critic_steps", &self.td3.state().critic_steps)
            .finish_non_exhaustive()
    }
}

fn shapes(config: &RunConfig) -> Result<(MlpLayout, ReplayBuffer), LearnerError> {
    let spec = config.evaluation_spec();
    let layout = spec.layout()?;
    let environment = env::make(&config.env)?;
    let transitions = TransitionLayout::new(environment.obs_dim(), environment.action_dim());
    let buffer = ReplayBuffer::new(
        transitions,
        config.pga.replay_capacity,
        environment.action_low(),
        environment.action_high(),
    )?;
    Ok((layout, buffer))
}

fn pool(config: &RunConfig) -> Result<rayon::ThreadPool, LearnerError> {
    let threads = match config.pga.threads {
        0 => std::thread::available_parallelism().map_or(1, |n| n.get()),
        n => n,
    };
    rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .thread_name(|i| format!("elites-learner-{i}"))
        .build()
        .map_err(LearnerError::from)
}

impl LearnerCore {
    /// A fresh learner for a new run (the replay buffer is allocated now).
    pub fn new(config: &RunConfig) -> Result<Self, LearnerError> {
        let (layout, buffer) = shapes(config)?;
        let mut rng = seed::rng(seed::derive(config.seed, Stream::Learner, &[INIT]));
        let td3 = Td3::new(&layout, config.pga.td3.clone(), &config.policy, &mut rng)?;
        Ok(Self {
            seed: config.seed,
            td3,
            buffer,
            pool: pool(config)?,
        })
    }

    /// The learner as committed with the run's last generation: its checkpoint and the
    /// replay chunks still alive, in row order.
    pub fn resume(
        config: &RunConfig,
        state: &[u8],
        chunks: &[ReplayChunk],
    ) -> Result<Self, LearnerError> {
        let (layout, mut buffer) = shapes(config)?;
        let state = Td3::state_from_bytes(state)?;
        let td3 = Td3::from_state(&layout, config.pga.td3.clone(), state)?;
        let width = buffer.layout().width();
        for chunk in chunks {
            let data = elites_proto::bytes_to_f32s(&chunk.data).ok_or_else(|| {
                LearnerError::Stored(format!(
                    "replay chunk of generation {} is not f32 data",
                    chunk.generation
                ))
            })?;
            if data.len() as u64 != chunk.rows * width as u64 {
                return Err(LearnerError::Stored(format!(
                    "replay chunk of generation {} holds {} values, not {} rows of {width}",
                    chunk.generation,
                    data.len(),
                    chunk.rows
                )));
            }
            buffer.restore(chunk.first_row, &data)?;
        }
        Ok(Self {
            seed: config.seed,
            td3,
            buffer,
            pool: pool(config)?,
        })
    }

    /// The replay buffer.
    pub fn buffer(&self) -> &ReplayBuffer {
        &self.buffer
    }

    /// The TD3 learner.
    pub fn td3(&self) -> &Td3 {
        &self.td3
    }

    /// Trains (for `generation >= 1` and a non-empty buffer) and improves `parents`.
    pub fn emit(
        &mut self,
        generation: u64,
        parents: &[Arc<[f32]>],
    ) -> Result<Emitted, LearnerError> {
        let stats = self.train(generation);
        let offspring = self.improve(generation, parents)?;
        Ok(Emitted {
            offspring,
            greedy: self.td3.greedy().into(),
            stats,
        })
    }

    /// The critic and greedy actor training of `generation` (nothing for generation 0
    /// or an empty buffer).
    pub fn train(&mut self, generation: u64) -> TrainStats {
        if generation == 0 || self.buffer.is_empty() {
            return TrainStats::default();
        }
        let mut rng = seed::rng(seed::derive(
            self.seed,
            Stream::Learner,
            &[TRAIN, generation],
        ));
        self.td3.train(&self.buffer, &mut rng)
    }

    /// The policy-gradient offspring of `parents` (copies when the buffer is empty).
    pub fn improve(
        &self,
        generation: u64,
        parents: &[Arc<[f32]>],
    ) -> Result<Vec<Arc<[f32]>>, LearnerError> {
        if self.buffer.is_empty() {
            return Ok(parents.to_vec());
        }
        let mut rng = seed::rng(seed::derive(
            self.seed,
            Stream::Learner,
            &[OFFSPRING, generation],
        ));
        let mut batches = PgBatches::default();
        self.td3
            .sample_pg_batches(&self.buffer, &mut rng, &mut batches);
        let td3 = &self.td3;
        // One group of parents per thread, each improved minibatch by minibatch (the
        // offspring do not depend on the grouping).
        let group = parents
            .len()
            .div_ceil(self.pool.current_num_threads())
            .max(1);
        let improved: Result<Vec<Vec<Vec<f32>>>, Td3Error> = self.pool.install(|| {
            parents
                .par_chunks(group)
                .map(|chunk| {
                    let chunk: Vec<&[f32]> = chunk.iter().map(|p| &p[..]).collect();
                    td3.improve_many(&chunk, &batches, &mut PgScratch::default())
                })
                .collect()
        });
        Ok(improved?.into_iter().flatten().map(Into::into).collect())
    }

    /// Appends `transitions` (the generation's rows in task order) and returns what to
    /// commit with `generation`.
    pub fn tell(&mut self, generation: u64, transitions: Vec<f32>) -> Result<Told, LearnerError> {
        let first_row = self.buffer.total_inserted();
        self.buffer.push(&transitions)?;
        let rows = self.buffer.total_inserted() - first_row;
        let chunk = (rows > 0).then(|| ReplayChunk {
            generation,
            first_row,
            rows,
            data: elites_proto::f32s_to_bytes(&transitions),
        });
        Ok(Told {
            commit: LearnerCommit {
                state: self.td3.to_bytes(),
                chunk,
                keep_from_row: self.buffer.oldest(),
            },
            replay_size: self.buffer.len() as u64,
            critic_steps: self.td3.state().critic_steps,
        })
    }
}

enum Command {
    Emit {
        generation: u64,
        parents: Vec<Arc<[f32]>>,
        reply: oneshot::Sender<Result<Emitted, LearnerError>>,
    },
    Tell {
        generation: u64,
        transitions: Vec<f32>,
        reply: oneshot::Sender<Result<Told, LearnerError>>,
    },
}

/// A [`LearnerCore`] on its own thread; commands run in the order they are sent.
pub struct Learner {
    tx: Option<mpsc::Sender<Command>>,
    thread: Option<JoinHandle<()>>,
    capacity: u64,
}

impl std::fmt::Debug for Learner {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Learner")
            .field("capacity", &self.capacity)
            .finish_non_exhaustive()
    }
}

impl Learner {
    /// Moves `core` onto a new thread.
    pub fn start(mut core: LearnerCore) -> Result<Self, LearnerError> {
        let capacity = core.buffer.capacity() as u64;
        let (tx, rx) = mpsc::channel::<Command>();
        let thread = std::thread::Builder::new()
            .name("elites-learner".into())
            .spawn(move || {
                for command in rx {
                    match command {
                        Command::Emit {
                            generation,
                            parents,
                            reply,
                        } => {
                            let _ = reply.send(core.emit(generation, &parents));
                        }
                        Command::Tell {
                            generation,
                            transitions,
                            reply,
                        } => {
                            let _ = reply.send(core.tell(generation, transitions));
                        }
                    }
                }
            })
            .map_err(LearnerError::Thread)?;
        Ok(Self {
            tx: Some(tx),
            thread: Some(thread),
            capacity,
        })
    }

    /// Replay buffer capacity.
    pub fn capacity(&self) -> u64 {
        self.capacity
    }

    /// Sends the command `command(reply)` to the learner thread and awaits the reply.
    async fn request<T>(
        &self,
        command: impl FnOnce(oneshot::Sender<Result<T, LearnerError>>) -> Command,
    ) -> Result<T, LearnerError> {
        let (reply, rx) = oneshot::channel();
        self.tx
            .as_ref()
            .ok_or(LearnerError::Gone)?
            .send(command(reply))
            .map_err(|_| LearnerError::Gone)?;
        rx.await.map_err(|_| LearnerError::Gone)?
    }

    /// See [`LearnerCore::emit`].
    pub async fn emit(
        &self,
        generation: u64,
        parents: Vec<Arc<[f32]>>,
    ) -> Result<Emitted, LearnerError> {
        self.request(|reply| Command::Emit {
            generation,
            parents,
            reply,
        })
        .await
    }

    /// See [`LearnerCore::tell`].
    pub async fn tell(&self, generation: u64, transitions: Vec<f32>) -> Result<Told, LearnerError> {
        self.request(|reply| Command::Tell {
            generation,
            transitions,
            reply,
        })
        .await
    }
}

impl Drop for Learner {
    fn drop(&mut self) {
        // Closing the channel ends the thread's loop after its current command.
        self.tx.take();
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

/// The learner record of a generation for storage and status.
pub fn record(told: &Told, stats: &TrainStats, greedy_fitness: Option<f32>) -> LearnerRecord {
    LearnerRecord {
        critic_loss: stats.critic_loss,
        mean_q: stats.mean_q,
        greedy_fitness: greedy_fitness.map(f64::from),
        replay_size: told.replay_size,
        critic_steps: told.critic_steps,
    }
}
