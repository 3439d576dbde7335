"""QDax peer of the PGA-MAP-Elites benchmark (bench/generation/run.sh): seconds per
generation of QDax's PGA-ME on its `pointmaze` environment with the settings of
bench/generation/pga_point_maze_final_xy.toml.

Set up as in QDax's examples/pgame.ipynb (v0.5.0): MLP policy (16, 16) with tanh
output, lecun_uniform kernels; PGAMEEmitter (QualityPGEmitter + isoline MixingEmitter);
the env's default descriptor (final x-y position); 1000 CVT centroids from 50,000
samples; an initial population of 128.

Compile time is excluded: the first generation (which jit-compiles `update`) is run
and blocked on before the timed generations, each of which is timed on its own with
block_until_ready. CVT and the initial population's evaluation are timed separately.

Prints one JSON object per line: the versions, the set-up times, then
  {"peer": "qdax", "case": "pga_point_maze_final_xy",
   "seconds_per_generation_median": ..., "mean": ..., "generations": N,
   "coverage": ..., "max_fitness": ...}
"""

import argparse
import json
import os
import platform
import statistics
import time

CASE = "pga_point_maze_final_xy"
ENV_NAME = "pointmaze"
EPISODE_LENGTH = 200
POLICY_HIDDEN = (16, 16)
CRITIC_HIDDEN = (16, 16)
ENV_BATCH_SIZE = 128
INIT_POPULATION = 128
NUM_CENTROIDS = 1000
NUM_CVT_SAMPLES = 50_000
ONE_THREAD_XLA_FLAGS = "--xla_cpu_multi_thread_eigen=false intra_op_parallelism_threads=1"


def parse_args():
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--generations", type=int, default=20, help="timed generations")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument(
        "--threads",
        type=int,
        default=1,
        help="1: set XLA_FLAGS to one intra-op thread (before importing jax); "
        "0: leave XLA's defaults (all cores)",
    )
    parser.add_argument(
        "--no-donate",
        action="store_true",
        help="do not donate the repertoire and emitter state to the jitted update "
        "(then XLA copies the 1M-transition replay buffer every generation)",
    )
    return parser.parse_args()


def main():
    args = parse_args()
    if args.threads == 1:
        os.environ["XLA_FLAGS"] = (os.environ.get("XLA_FLAGS", "") + " " + ONE_THREAD_XLA_FLAGS).strip()
    elif args.threads != 0:
        raise SystemExit("--threads must be 1 or 0")

    # Imported after XLA_FLAGS is set.
    import functools

    import brax
    import flax
    import jax
    import jax.numpy as jnp
    import jaxlib
    import optax
    import qdax
    import qdax.tasks.brax.v1 as environments
    from qdax.core.containers.mapelites_repertoire import compute_cvt_centroids
    from qdax.core.emitters.mutation_operators import isoline_variation
    from qdax.core.emitters.pga_me_emitter import PGAMEConfig, PGAMEEmitter
    from qdax.core.map_elites import MAPElites
    from qdax.core.neuroevolution.buffers.buffer import QDTransition
    from qdax.core.neuroevolution.networks.networks import MLP
    from qdax.tasks.brax.v1.env_creators import scoring_function_brax_envs
    from qdax.utils.metrics import default_qd_metrics

    print(
        json.dumps(
            {
                "peer": "qdax",
                "qdax": qdax.__version__,
                "jax": jax.__version__,
                "jaxlib": jaxlib.__version__,
                "flax": flax.__version__,
                "brax": brax.__version__,
                "optax": optax.__version__,
                "python": platform.python_version(),
                "devices": [str(d) for d in jax.devices()],
                "xla_flags": os.environ.get("XLA_FLAGS", ""),
                "affinity": sorted(os.sched_getaffinity(0)),
            }
        ),
        flush=True,
    )

    env = environments.create(ENV_NAME, episode_length=EPISODE_LENGTH)
    reset_fn = jax.jit(env.reset)
    key = jax.random.key(args.seed)

    policy_network = MLP(
        layer_sizes=POLICY_HIDDEN + (env.action_size,),
        kernel_init=jax.nn.initializers.lecun_uniform(),
        final_activation=jnp.tanh,
    )
    key, subkey = jax.random.split(key)
    keys = jax.random.split(subkey, num=INIT_POPULATION)
    fake_batch = jnp.zeros(shape=(INIT_POPULATION, env.observation_size))
    init_variables = jax.vmap(policy_network.init)(keys, fake_batch)

    def play_step_fn(env_state, policy_params, key):
        actions = policy_network.apply(policy_params, env_state.obs)
        state_desc = env_state.info["state_descriptor"]
        next_state = env.step(env_state, actions)
        transition = QDTransition(
            obs=env_state.obs,
            next_obs=next_state.obs,
            rewards=next_state.reward,
            dones=next_state.done,
            actions=actions,
            truncations=next_state.info["truncation"],
            state_desc=state_desc,
            next_state_desc=next_state.info["state_descriptor"],
        )
        return next_state, policy_params, key, transition

    scoring_fn = functools.partial(
        scoring_function_brax_envs,
        episode_length=EPISODE_LENGTH,
        play_reset_fn=reset_fn,
        play_step_fn=play_step_fn,
        descriptor_extractor=environments.descriptor_extractor[ENV_NAME],
    )
    metrics_fn = functools.partial(
        default_qd_metrics,
        qd_offset=environments.reward_offset[ENV_NAME] * EPISODE_LENGTH,
    )

    config = PGAMEConfig(
        env_batch_size=ENV_BATCH_SIZE,
        proportion_mutation_ga=0.5,
        num_critic_training_steps=300,
        num_pg_training_steps=100,
        replay_buffer_size=1_000_000,
        critic_hidden_layer_size=CRITIC_HIDDEN,
        critic_learning_rate=3e-4,
        greedy_learning_rate=3e-4,
        policy_learning_rate=1e-3,
        noise_clip=0.5,
        policy_noise=0.2,
        discount=0.99,
        reward_scaling=1.0,
        batch_size=256,
        soft_tau_update=0.005,
        policy_delay=2,
    )
    variation_fn = functools.partial(isoline_variation, iso_sigma=0.05, line_sigma=0.1)
    emitter = PGAMEEmitter(
        config=config,
        policy_network=policy_network,
        env=env,
        variation_fn=variation_fn,
    )
    map_elites = MAPElites(scoring_function=scoring_fn, emitter=emitter, metrics_function=metrics_fn)

    t0 = time.perf_counter()
    key, subkey = jax.random.split(key)
    min_desc, max_desc = env.descriptor_limits
    centroids = compute_cvt_centroids(
        num_descriptors=env.descriptor_length,
        num_init_cvt_samples=NUM_CVT_SAMPLES,
        num_centroids=NUM_CENTROIDS,
        minval=min_desc,
        maxval=max_desc,
        key=subkey,
    )
    centroids.block_until_ready()
    cvt_seconds = time.perf_counter() - t0

    t0 = time.perf_counter()
    key, subkey = jax.random.split(key)
    repertoire, emitter_state, _ = map_elites.init(init_variables, centroids, subkey)
    jax.block_until_ready((repertoire, emitter_state))
    init_seconds = time.perf_counter() - t0

    donate = () if args.no_donate else (0, 1)
    update = jax.jit(map_elites.update, donate_argnums=donate)
    if donate:
        # init() leaves some leaves sharing one buffer (e.g. the greedy actor and its
        # target are both genotypes[0]); a donated buffer must appear only once.
        repertoire, emitter_state = jax.tree.map(jnp.copy, (repertoire, emitter_state))

    t0 = time.perf_counter()
    key, subkey = jax.random.split(key)
    repertoire, emitter_state, metrics = update(repertoire, emitter_state, subkey)
    jax.block_until_ready((repertoire, emitter_state, metrics))
    compile_seconds = time.perf_counter() - t0
    print(
        json.dumps(
            {
                "peer": "qdax",
                "case": CASE,
                "cvt_seconds": round(cvt_seconds, 3),
                "init_population_seconds_incl_compile": round(init_seconds, 3),
                "first_generation_seconds_incl_compile": round(compile_seconds, 3),
            }
        ),
        flush=True,
    )

    times = []
    for _ in range(args.generations):
        key, subkey = jax.random.split(key)
        t0 = time.perf_counter()
        repertoire, emitter_state, metrics = update(repertoire, emitter_state, subkey)
        jax.block_until_ready((repertoire, emitter_state, metrics))
        times.append(time.perf_counter() - t0)

    print(
        json.dumps(
            {
                "peer": "qdax",
                "case": CASE,
                "threads": args.threads,
                "donate": not args.no_donate,
                "seconds_per_generation_median": round(statistics.median(times), 4),
                "mean": round(statistics.fmean(times), 4),
                "min": round(min(times), 4),
                "max": round(max(times), 4),
                "seconds": [round(t, 5) for t in times],
                "generations": args.generations,
                "coverage": round(float(metrics["coverage"]), 2),
                "max_fitness": round(float(metrics["max_fitness"]), 3),
                "qd_score": round(float(metrics["qd_score"]), 1),
            }
        ),
        flush=True,
    )


if __name__ == "__main__":
    main()
