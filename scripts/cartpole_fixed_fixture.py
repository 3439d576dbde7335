"""Generates common/tests/fixtures/cartpole_fixed.json: Gymnasium CartPole-v1 episodes with a
modified pole length set as a user does it, `env.unwrapped.length = l` after make, which
leaves `polemass_length` at the 0.05 (= 0.1 * 0.5) that CartPole's `__init__` computed.

This is the `env.pole_mass_length = "fixed"` reading of elites' CartPole; the older fixture
common/tests/fixtures/cartpole.json assigns `polemass_length = masspole * l` as well (the
`"follows_length"` reading). The format is that fixture's `modified` section.

Usage (Gymnasium 1.4.0, numpy; the fixture records the versions it was made with):

    python3.11 -m venv /tmp/gymvenv && /tmp/gymvenv/bin/pip install gymnasium==1.4.0 numpy
    /tmp/gymvenv/bin/python scripts/cartpole_fixed_fixture.py \
        > common/tests/fixtures/cartpole_fixed.json

The script asserts that a pure-Python float64 replay in Gymnasium's operation order, with
`polemass_length = 0.05`, reproduces every stored state bit for bit, and that the
`polemass_length = masspole * l` reading does not (so the fixture tells the readings apart).
"""

import json
import math
import platform
import sys

import gymnasium as gym
import numpy as np

BASE = 1000
# Thesis grid (Definition 24): g_i = 5i - 2.5, l_j = 0.5j - 0.25 (l_j assigned to
# Gymnasium's `length`, the HALF length of the pole).
CASES = [(7.5, 0.75), (2.5, 0.25), (17.5, 1.25), (12.5, 2.25)]
RANDOM_SEEDS = range(5)
CONTROLLER_SEED = 5
STEPS = 500


def controller(state):
    x, x_dot, theta, theta_dot = (float(v) for v in state)
    return 1 if theta + 0.3 * theta_dot + 0.01 * x + 0.05 * x_dot > 0 else 0


def params(u):
    return {
        "gravity": float(u.gravity),
        "masscart": float(u.masscart),
        "masspole": float(u.masspole),
        "total_mass": float(u.total_mass),
        "length": float(u.length),
        "polemass_length": float(u.polemass_length),
        "force_mag": float(u.force_mag),
        "tau": float(u.tau),
        "kinematics_integrator": u.kinematics_integrator,
        "theta_threshold_radians": float(u.theta_threshold_radians),
        "x_threshold": float(u.x_threshold),
    }


def python_step(state, action, p, polemass_length, reordered=False):
    """Gymnasium's Euler step in pure Python float64 (`reordered` re-associates a product)."""
    x, x_dot, theta, theta_dot = state
    force = p["force_mag"] if action == 1 else -p["force_mag"]
    costheta = math.cos(theta)
    sintheta = math.sin(theta)
    if reordered:
        temp = (force + (polemass_length * theta_dot) * theta_dot * sintheta) / p["total_mass"]
    else:
        temp = (force + polemass_length * (theta_dot * theta_dot) * sintheta) / p["total_mass"]
    thetaacc = (p["gravity"] * sintheta - costheta * temp) / (
        p["length"] * (4.0 / 3.0 - p["masspole"] * (costheta * costheta) / p["total_mass"])
    )
    xacc = temp - polemass_length * thetaacc * costheta / p["total_mass"]
    x = x + p["tau"] * x_dot
    x_dot = x_dot + p["tau"] * xacc
    theta = theta + p["tau"] * theta_dot
    theta_dot = theta_dot + p["tau"] * thetaacc
    return [x, x_dot, theta, theta_dot]


def episode(g, l, kind, seed, case):
    env = gym.make("CartPole-v1")
    u = env.unwrapped
    u.gravity = g
    u.length = l  # polemass_length is NOT touched: it stays masspole * 0.5 = 0.05
    obs, _ = env.reset(seed=seed)
    reset_state = [float(v) for v in u.state]
    rng = np.random.default_rng(BASE + 900 + 10 * case + seed)
    planned = rng.integers(0, 2, STEPS)
    actions, states, rewards, terminated, truncated = [], [], [], [], []
    state = reset_state
    for t in range(STEPS):
        a = controller(state) if kind == "controller_actions" else int(planned[t])
        _, r, term, trunc, _ = env.step(a)
        state = [float(v) for v in u.state]
        actions.append(a)
        states.append(state)
        rewards.append(float(r))
        terminated.append(bool(term))
        truncated.append(bool(trunc))
        if term or trunc:
            break
    p = params(u)
    env.close()
    assert p["polemass_length"] == 0.05 and p["length"] == l and p["gravity"] == g
    # Bit-exact pure-Python replay with the fixed polemass_length; the other reading and a
    # re-associated port diverge.
    exact, follows, reordered = list(reset_state), list(reset_state), list(reset_state)
    follows_differs = False
    divergence = None
    for t, a in enumerate(actions):
        exact = python_step(exact, a, p, p["polemass_length"])
        assert exact == states[t], (g, l, kind, seed, t)
        follows = python_step(follows, a, p, p["masspole"] * l)
        follows_differs |= follows != states[t]
        reordered = python_step(reordered, a, p, p["polemass_length"], reordered=True)
        if divergence is None and max(abs(u - v) for u, v in zip(reordered, states[t])) > 1e-9:
            divergence = t
    assert follows_differs, (g, l, kind, seed)
    return {
        "g": g,
        "l": l,
        "kind": kind,
        "seed": seed,
        "reset_state": reset_state,
        "reset_obs_float32": [float(v) for v in obs],
        "actions": actions,
        "states": states,
        "rewards": rewards,
        "terminated": terminated,
        "truncated": truncated,
        "steps": len(actions),
        "params": p,
        "reordered_port_divergence_step": divergence,
    }


ABOUT = (
    "Gymnasium CartPole-v1, modified pole length with polemass_length LEFT AT ITS __init__ "
    "VALUE (elites' env.pole_mass_length = \"fixed\"). Made by scripts/cartpole_fixed_fixture.py "
    "(python 3.11, gymnasium 1.4.0, numpy): env = gymnasium.make('CartPole-v1') (TimeLimit 500, "
    "PassiveEnvChecker, OrderEnforcing); then env.unwrapped.gravity = g and env.unwrapped.length "
    "= l after make and before reset, and NOTHING ELSE (polemass_length stays masspole*0.5 = "
    "0.05, total_mass, masspole, masscart, force_mag, tau unchanged), as a user assigning the "
    "attributes does. l is assigned to gymnasium's 'length', HALF the pole length; (g, l) from "
    "the thesis grid g_i = 5i-2.5, l_j = 0.5j-0.25: (7.5, 0.75), (2.5, 0.25), (17.5, 1.25), "
    "(12.5, 2.25) = 'modified' cases 0..3 in that order. reset_state = env.unwrapped.state "
    "(float64) after env.reset(seed=seed); reset_obs_float32 = returned obs (float32, printed "
    "as float64). Then env.step(int(a)) until terminated or truncated; states[t] = "
    "env.unwrapped.state (float64) AFTER step t, rewards[t], terminated[t], truncated[t] "
    "(TimeLimit at 500 steps). State = [x, x_dot, theta, theta_dot]. kind 'random_actions' "
    "(seeds 0..4): actions np.random.default_rng(1000+900+10*case+seed).integers(0,2,500), "
    "only the first 'steps' listed. kind 'controller_actions' (seed 5): actions produced online "
    "by a=1 if theta+0.3*theta_dot+0.01*x+0.05*x_dot>0 else 0 from the previous state, recorded "
    "(replay them as a fixed sequence). 'params' records every physical attribute actually used "
    "(polemass_length 0.05 everywhere). A pure-Python float64 replay from reset_state with "
    "math.sin/math.cos in gymnasium's operation order temp=(force+polemass_length*(theta_dot*"
    "theta_dot)*sin)/total_mass; thetaacc=(gravity*sin-cos*temp)/(length*(4.0/3.0-masspole*"
    "(cos*cos)/total_mass)); xacc=temp-polemass_length*thetaacc*cos/total_mass with "
    "polemass_length = 0.05 reproduces EVERY stored state BIT-EXACTLY (asserted), and the same "
    "replay with polemass_length = 0.1*l differs in every episode (asserted). "
    "'reordered_port_divergence_step' = first step where a replay computing "
    "(polemass_length*theta_dot)*theta_dot differs by >1e-9 (null = never)."
)


def main():
    modified = []
    for case, (g, l) in enumerate(CASES):
        for seed in RANDOM_SEEDS:
            modified.append(episode(g, l, "random_actions", seed, case))
        modified.append(episode(g, l, "controller_actions", CONTROLLER_SEED, case))
    fixture = {
        "about": ABOUT,
        "base_seed": BASE,
        "reading": "fixed",
        "modified": modified,
        "versions": {
            "python": platform.python_version(),
            "numpy": np.__version__,
            "gymnasium": gym.__version__,
        },
    }
    json.dump(fixture, sys.stdout, separators=(",", ":"))
    sys.stdout.write("\n")


if __name__ == "__main__":
    main()
