"""PyTorch peer of the learner benchmark (common/benches/learner.rs): one TD3 critic
update and one policy-gradient step of an offspring, batch 256, fp32, CPU.

Both steps run on a fixed, pre-sampled random batch, so the timed loop contains no
replay sampling, only the update itself. The networks:

  actor   Linear(obs,h1)-ReLU-Linear(h1,h2)-ReLU-Linear(h2,act)-tanh
  critic  Linear(obs+act,h1)-ReLU-Linear(h1,h2)-ReLU-Linear(h2,1), two independent
          ones, each with a target copy; a target copy of the actor too.

critic_step: TD3 target with clipped policy noise and the min of the two target
critics, loss = MSE(Q1) + MSE(Q2), one Adam step (lr 3e-4) over both critics, then a
soft update (tau 0.005) of both target critics (--no-target-update leaves it out).
pg_step: loss = -mean(Q1(s, actor(s))) with the critic frozen, one Adam step (lr 1e-3)
on the actor.

Prints one JSON object per line: first the versions, then one per case and step:
  {"peer": "torch", "case": "point_maze", "step": "critic_step", "threads": 1,
   "us_per_step": ...}
"""

import argparse
import json
import platform
import statistics
import time

import torch
from torch import nn

CASES = {
    # name: (obs, act, h1, h2)
    "point_maze": (2, 2, 16, 16),
    "ant": (29, 8, 64, 64),
}
STEPS = ("critic_step", "pg_step")
BATCH = 256
DISCOUNT = 0.99
TAU = 0.005
POLICY_NOISE = 0.2
NOISE_CLIP = 0.5
CRITIC_LR = 3e-4
POLICY_LR = 1e-3


def mlp(n_in, h1, h2, n_out, tanh):
    layers = [nn.Linear(n_in, h1), nn.ReLU(), nn.Linear(h1, h2), nn.ReLU(), nn.Linear(h2, n_out)]
    if tanh:
        layers.append(nn.Tanh())
    return nn.Sequential(*layers)


def frozen_copy(net):
    copy = mlp_like(net)
    copy.load_state_dict(net.state_dict())
    for p in copy.parameters():
        p.requires_grad_(False)
    return copy


def mlp_like(net):
    linears = [m for m in net if isinstance(m, nn.Linear)]
    tanh = isinstance(net[-1], nn.Tanh)
    return mlp(
        linears[0].in_features,
        linears[0].out_features,
        linears[1].out_features,
        linears[2].out_features,
        tanh,
    )


def make_adam(params, lr, impl):
    if impl == "fused":
        return torch.optim.Adam(params, lr=lr, fused=True)
    if impl == "foreach":
        return torch.optim.Adam(params, lr=lr, foreach=True)
    return torch.optim.Adam(params, lr=lr, foreach=False)


def make_batch(obs, act, gen):
    s = torch.randn(BATCH, obs, generator=gen)
    a = torch.rand(BATCH, act, generator=gen) * 2 - 1
    r = torch.randn(BATCH, 1, generator=gen)
    term = (torch.rand(BATCH, 1, generator=gen) < 0.05).float()
    s2 = torch.randn(BATCH, obs, generator=gen)
    return s, a, r, term, s2


def make_critic_step(obs, act, h1, h2, adam_impl, gen, target_update=True):
    actor = mlp(obs, h1, h2, act, tanh=True)
    q1 = mlp(obs + act, h1, h2, 1, tanh=False)
    q2 = mlp(obs + act, h1, h2, 1, tanh=False)
    target_actor = frozen_copy(actor)
    q1_t = frozen_copy(q1)
    q2_t = frozen_copy(q2)
    params = list(q1.parameters()) + list(q2.parameters())
    target_params = list(q1_t.parameters()) + list(q2_t.parameters())
    opt = make_adam(params, CRITIC_LR, adam_impl)
    s, a, r, term, s2 = make_batch(obs, act, gen)
    not_done_discount = DISCOUNT * (1.0 - term)

    def step():
        with torch.no_grad():
            noise = (torch.randn_like(a) * POLICY_NOISE).clamp_(-NOISE_CLIP, NOISE_CLIP)
            a2 = (target_actor(s2) + noise).clamp_(-1.0, 1.0)
            sa2 = torch.cat((s2, a2), dim=1)
            y = torch.addcmul(r, not_done_discount, torch.minimum(q1_t(sa2), q2_t(sa2)))
        sa = torch.cat((s, a), dim=1)
        loss = nn.functional.mse_loss(q1(sa), y) + nn.functional.mse_loss(q2(sa), y)
        opt.zero_grad(set_to_none=True)
        loss.backward()
        opt.step()
        if target_update:
            with torch.no_grad():
                torch._foreach_lerp_(target_params, params, TAU)

    return step


def make_pg_step(obs, act, h1, h2, adam_impl, gen):
    actor = mlp(obs, h1, h2, act, tanh=True)
    q1 = frozen_copy(mlp(obs + act, h1, h2, 1, tanh=False))
    opt = make_adam(actor.parameters(), POLICY_LR, adam_impl)
    s, _, _, _, _ = make_batch(obs, act, gen)

    def step():
        loss = -q1(torch.cat((s, actor(s)), dim=1)).mean()
        opt.zero_grad(set_to_none=True)
        loss.backward()
        opt.step()

    return step


def time_step(step, steps, warmup, repeats):
    for _ in range(warmup):
        step()
    per_step = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        for _ in range(steps):
            step()
        per_step.append((time.perf_counter() - t0) / steps)
    return statistics.median(per_step), per_step


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--threads", type=int, default=1)
    parser.add_argument("--steps", type=int, default=2000, help="timed steps per repeat")
    parser.add_argument("--warmup", type=int, default=200)
    parser.add_argument("--repeats", type=int, default=5, help="median over this many")
    parser.add_argument("--cases", default="point_maze,ant", help="comma-separated: " + ",".join(CASES))
    parser.add_argument("--step-kinds", default=",".join(STEPS), help="comma-separated: " + ",".join(STEPS))
    parser.add_argument(
        "--adam",
        default="fused",
        choices=("fused", "foreach", "for", "all"),
        help="torch.optim.Adam implementation (fused is the fastest on these sizes; all = time each)",
    )
    parser.add_argument(
        "--no-target-update",
        action="store_true",
        help="leave the soft update of the target critics out of critic_step",
    )
    args = parser.parse_args()

    torch.set_num_threads(args.threads)
    torch.set_num_interop_threads(args.threads)
    torch.manual_seed(0)
    print(
        json.dumps(
            {
                "peer": "torch",
                "torch_version": torch.__version__,
                "python": platform.python_version(),
                "num_threads": torch.get_num_threads(),
                "num_interop_threads": torch.get_num_interop_threads(),
                "mkldnn": torch.backends.mkldnn.is_available(),
                "cpu_capability": torch.backends.cpu.get_cpu_capability(),
            }
        ),
        flush=True,
    )
    adams = ("fused", "foreach", "for") if args.adam == "all" else (args.adam,)
    for case in args.cases.split(","):
        obs, act, h1, h2 = CASES[case]
        for kind in args.step_kinds.split(","):
            for adam in adams:
                gen = torch.Generator().manual_seed(1)
                if kind == "critic_step":
                    step = make_critic_step(obs, act, h1, h2, adam, gen, not args.no_target_update)
                else:
                    step = make_pg_step(obs, act, h1, h2, adam, gen)
                median, all_runs = time_step(step, args.steps, args.warmup, args.repeats)
                print(
                    json.dumps(
                        {
                            "peer": "torch",
                            "case": case,
                            "step": kind,
                            "threads": args.threads,
                            "adam": adam,
                            "target_update": kind == "critic_step" and not args.no_target_update,
                            "batch": BATCH,
                            "us_per_step": round(median * 1e6, 3),
                            "us_per_step_min": round(min(all_runs) * 1e6, 3),
                            "us_per_step_runs": [round(t * 1e6, 3) for t in all_runs],
                            "steps": args.steps,
                        }
                    ),
                    flush=True,
                )


if __name__ == "__main__":
    main()
