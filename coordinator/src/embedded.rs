//! Embedded workers: rollout threads of the coordinator's own process. They take part in
//! the lease protocol like remote workers (register, poll, report, goodbye) but call the
//! engine directly instead of going through gRPC, and they evaluate with the same
//! [`TaskEvaluator`], so a task gives the same result on either.

use crate::engine::{Engine, EngineError, LOCAL_PEER};
use crate::untrusted::{MAX_MESSAGE_CHARS, shown};
use elites_common::ids::WorkerId;
use elites_common::task::{TaskEvaluator, Verdict};
use std::time::Duration;
use tokio::runtime::Handle;
use tokio_util::sync::CancellationToken;

/// The wait before trying again after the engine refused a call.
const RETRY_AFTER: Duration = Duration::from_millis(100);

/// Running embedded workers; [`EmbeddedWorkers::stop`] drains and joins them.
#[derive(Debug)]
pub struct EmbeddedWorkers {
    threads: Vec<std::thread::JoinHandle<()>>,
    stop: CancellationToken,
}

impl EmbeddedWorkers {
    /// Starts `count` workers on `engine`, each on a thread of its own. Must be called
    /// inside a Tokio runtime (the workers wait for tasks on it).
    pub fn start(engine: &Engine, count: usize) -> std::io::Result<Self> {
        let runtime = Handle::current();
        let stop = CancellationToken::new();
        let mut threads = Vec::with_capacity(count);
        for i in 0..count {
            let (engine, runtime, token) = (engine.clone(), runtime.clone(), stop.clone());
            let spawned = std::thread::Builder::new()
                .name(format!("embedded-worker-{i}"))
                .spawn(move || work(&engine, &runtime, &token));
            match spawned {
                Ok(t) => threads.push(t),
                Err(e) => {
                    stop.cancel();
                    return Err(e);
                }
            }
        }
        Ok(Self { threads, stop })
    }

    /// Stops the workers: each finishes and reports the task it holds, then says goodbye.
    pub async fn stop(self) {
        self.stop.cancel();
        for t in self.threads {
            let _ = tokio::task::spawn_blocking(move || t.join()).await;
        }
    }
}

/// One worker's life: one task at a time (in process, holding more saves no round trip),
/// each result reported as soon as it is known.
fn work(engine: &Engine, runtime: &Handle, stop: &CancellationToken) {
    let mut evaluator = TaskEvaluator::new();
    let mut worker: Option<WorkerId> = None;
    while !stop.is_cancelled() {
        let id = match worker {
            Some(id) => id,
            None => match engine.register(LOCAL_PEER, "") {
                Ok(id) => *worker.insert(id),
                Err(e) => {
                    tracing::warn!("embedded worker cannot register: {e}");
                    pause(runtime, stop);
                    continue;
                }
            },
        };
        let polled = runtime.block_on(async {
            tokio::select! {
                r = engine.poll(id, 1) => Some(r),
                () = stop.cancelled() => None,
            }
        });
        let tasks = match polled {
            None => break,
            Some(Ok(tasks)) => tasks,
            Some(Err(EngineError::UnknownWorker(_))) => {
                worker = None;
                continue;
            }
            Some(Err(e)) => {
                tracing::warn!("embedded worker {id}: poll failed: {e}");
                pause(runtime, stop);
                continue;
            }
        };
        for task in tasks {
            // A spec the engine no longer serves belongs to a finished run: the lease
            // expires with it.
            let Some(spec) = engine.spec(&task.spec_hash) else {
                continue;
            };
            let result = evaluator.evaluate(&task, &spec);
            match engine.report(id, vec![result]) {
                Ok(verdicts) => {
                    for v in verdicts {
                        if let Verdict::Rejected(why) = v {
                            tracing::error!(
                                "the engine rejected the result of task {}: {}",
                                task.task,
                                shown(&why, MAX_MESSAGE_CHARS)
                            );
                        }
                    }
                }
                Err(EngineError::UnknownWorker(_)) => worker = None,
                Err(e) => {
                    tracing::error!("the engine refused the result of task {}: {e}", task.task)
                }
            }
        }
    }
    if let Some(id) = worker {
        engine.goodbye(id);
    }
}

/// Waits [`RETRY_AFTER`], or less if the workers are stopped meanwhile.
fn pause(runtime: &Handle, stop: &CancellationToken) {
    runtime.block_on(async {
        tokio::select! {
            () = tokio::time::sleep(RETRY_AFTER) => {}
            () = stop.cancelled() => {}
        }
    });
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::engine::{GenerationTasks, TaskOutput};
    use elites_common::evaluation::EvaluationSpec;
    use elites_common::ids::RunId;
    use elites_common::task::SpecBundle;
    use std::sync::Arc;

    #[tokio::test(flavor = "multi_thread", worker_threads = 2)]
    async fn embedded_workers_evaluate_as_an_evaluator_does() {
        let engine = crate::engine::tests::engine();
        let spec = EvaluationSpec {
            transitions: true,
            descriptor: elites_common::descriptor::DescriptorConfig {
                kind: elites_common::descriptor::DescriptorKind::FinalXy,
                ..Default::default()
            },
            ..Default::default()
        };
        let descriptor_dim = spec.descriptor_dim().unwrap();
        let layout = spec.transition_layout().unwrap();
        let genome = elites_common::policy::init_genome(
            &spec.layout().unwrap(),
            &spec.policy,
            &mut elites_common::seed::rng(4),
        );
        let evaluation = elites_common::evaluation::Evaluator::new(&spec, None)
            .unwrap()
            .evaluate(&genome, 1)
            .unwrap();
        let bundle = Arc::new(SpecBundle::new(spec, None).unwrap());
        let run = RunId("r".into());
        engine.serve_run(run.clone(), Arc::clone(&bundle));
        engine.begin_generation(GenerationTasks {
            run_id: run.clone(),
            generation: 0,
            spec_hash: bundle.hash.clone(),
            descriptor_dim,
            genomes: vec![Arc::from(genome)],
            seeds: vec![1],
        });
        assert_eq!(
            layout.rows(&evaluation.transitions),
            evaluation.steps as usize
        );
        let workers = EmbeddedWorkers::start(&engine, 2).unwrap();
        let results = engine.generation_results(&run).await.unwrap();
        assert_eq!(results, vec![TaskOutput::Evaluated(evaluation)]);
        workers.stop().await;
        assert_eq!(engine.connected_workers(), 0);
    }
}
