"""Environment steps per second of Gymnasium's MuJoCo environments on one thread.

The peer of `cargo bench -p elites-common --bench env_steps` (see bench/README.md,
"Environment steps"). For each environment (`--envs`, default Ant-v5,Walker2d-v5), made
with `gymnasium.make(name)` as a user would (so with its default wrappers: TimeLimit at
the registered episode length, OrderEnforcing, PassiveEnvChecker), steps it for
`--seconds` of wall time with uniform random actions, resetting whenever a step is
terminated or truncated (resets are in the count and the time), in two variants:

  sample        a = env.action_space.sample() every step (action_space seeded), the
                usual random-agent loop; the sampling is charged to the environment;
  pregenerated  ACTION_BLOCK actions drawn before timing with numpy's default_rng
                (uniform in [low, high], float32) and cycled through, as the elites side
                does, so that the loop's only cost besides the environment is a list
                index.

Prints, per environment and variant,

  RESULT env_steps env=<name> variant=<v> steps=<n> seconds=<s> steps_per_second=<x> resets=<r>

plus `RESULT action_sample env=<name> us_per_sample=<x>` (the cost of one
`action_space.sample()` alone) and an `INFO` line with the versions, the physics
timestep, frame_skip and episode length. The thread pools of numpy's BLAS and OpenMP are
limited to one thread before numpy is imported; pin the process to one core with
`taskset -c 0` as bench/env_steps/run.sh does.
"""

import os

for _var in ("OMP_NUM_THREADS", "MKL_NUM_THREADS", "OPENBLAS_NUM_THREADS", "NUMEXPR_NUM_THREADS"):
    os.environ[_var] = "1"

import argparse  # noqa: E402
import time  # noqa: E402

import gymnasium as gym  # noqa: E402
import mujoco  # noqa: E402
import numpy as np  # noqa: E402

ACTION_BLOCK = 8192  # as common/benches/env_steps.rs
CLOCK_STRIDE = 64  # steps between two readings of the clock, as on the elites side
WARMUP_STEPS = 1000  # untimed steps before each measurement


def measure(env, seconds, variant, seed, reseed):
    """(steps, resets, seconds) of stepping `env` for `seconds` of wall time."""
    space = env.action_space
    space.seed(seed)
    if variant == "pregenerated":
        rng = np.random.default_rng(seed)
        block = rng.uniform(space.low, space.high, size=(ACTION_BLOCK,) + space.shape).astype(space.dtype)
        actions = list(block)  # row views: indexing a list is cheaper than a 2-D array
    env.reset(seed=seed)
    reset_seed = seed
    resets = 0
    next_action = 0
    step = env.step
    reset = env.reset
    sample = space.sample

    def run(n):
        nonlocal next_action, reset_seed, resets
        for _ in range(n):
            if variant == "sample":
                a = sample()
            else:
                a = actions[next_action]
                next_action = next_action + 1 if next_action + 1 < ACTION_BLOCK else 0
            _, _, terminated, truncated, _ = step(a)
            if terminated or truncated:
                if reseed:
                    reset_seed += 1
                    reset(seed=reset_seed)
                else:
                    reset()
                resets += 1

    run(WARMUP_STEPS)
    resets = 0
    budget = float(seconds)
    steps = 0
    start = time.perf_counter()
    while True:
        run(CLOCK_STRIDE)
        steps += CLOCK_STRIDE
        elapsed = time.perf_counter() - start
        if elapsed >= budget:
            return steps, resets, elapsed


def sample_cost(env, seed, n=20000):
    """Microseconds per env.action_space.sample() alone."""
    space = env.action_space
    space.seed(seed)
    sample = space.sample
    start = time.perf_counter()
    for _ in range(n):
        sample()
    return (time.perf_counter() - start) / n * 1e6


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--envs", default="Ant-v5,Walker2d-v5", help="comma-separated Gymnasium ids")
    parser.add_argument("--seconds", type=float, default=10.0, help="wall-time budget per environment and variant")
    parser.add_argument("--variants", default="sample,pregenerated", help="comma-separated: sample, pregenerated")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument(
        "--reseed",
        action="store_true",
        help="reset with a new seed every episode (reset(seed=...), which re-creates the "
        "environment's generator) instead of the usual reset() that continues it",
    )
    args = parser.parse_args()
    variants = [v.strip() for v in args.variants.split(",") if v.strip()]
    for v in variants:
        if v not in ("sample", "pregenerated"):
            parser.error(f"unknown variant {v!r}")
    print(f"INFO versions gymnasium={gym.__version__} mujoco={mujoco.__version__} numpy={np.__version__}", flush=True)
    for name in [n.strip() for n in args.envs.split(",") if n.strip()]:
        env = gym.make(name)
        u = env.unwrapped
        frame_skip = getattr(u, "frame_skip", None)
        timestep = float(u.model.opt.timestep) if hasattr(u, "model") else None
        print(
            f"INFO env={name} obs_dim={env.observation_space.shape[0]} action_dim={env.action_space.shape[0]} "
            f"episode_length={env.spec.max_episode_steps} frame_skip={frame_skip} timestep={timestep}",
            flush=True,
        )
        print(f"RESULT action_sample env={name} us_per_sample={sample_cost(env, args.seed):.3f}", flush=True)
        for variant in variants:
            steps, resets, seconds = measure(env, args.seconds, variant, args.seed, args.reseed)
            print(
                f"RESULT env_steps env={name} variant={variant} steps={steps} seconds={seconds:.4f} "
                f"steps_per_second={steps / seconds:.1f} resets={resets}",
                flush=True,
            )
        env.close()


if __name__ == "__main__":
    main()
