"""POT's exact optimal transport (`ot.emd2`, network simplex), the peer of
`common/benches/ot.rs`.

Same cases, same distributions (numpy default_rng, not the Rust arrays):
- hist500: 500-bin histograms, Exp(1) weights with each bin zeroed with probability 0.1,
  normalised; cost = Euclidean distances between 500 uniform points in [0, 1]^3.
- pc200_d{4,23}_{euclidean,sqeuclidean}: x ~ N(0, I_d), y ~ N(0.5, I_d), 200 points each,
  uniform weights; timed as ot.dist(x, y, metric) + ot.emd2(a, b, M), as the Rust side
  computes its cost matrix inside emd_point_clouds.

Each case solves INSTANCES instances REPS times each and prints
`RESULT ot case=<name> seconds_per_call=<mean> value=<mean optimal cost>`.
Usage: ot_pot.py [--cases a,b] [--instances N] [--reps N] [--smoke]
"""

import argparse
import time

import numpy as np
import ot


def histogram(rng, n):
    w = rng.exponential(1.0, n)
    w[rng.random(n) < 0.1] = 0.0
    return w / w.sum()


def hist_case(name, bins, instances, reps, seed):
    rng = np.random.default_rng(seed)
    seconds = value = 0.0
    for _ in range(instances):
        p = rng.random((bins, 3))
        cost = ot.dist(p, p, metric="euclidean")
        a = histogram(rng, bins)
        b = histogram(rng, bins)
        start = time.perf_counter()
        for _ in range(reps):
            v = ot.emd2(a, b, cost)
        seconds += time.perf_counter() - start
        value += v
    report(name, seconds, instances * reps, value / instances)


def cloud_case(name, points, dim, metric, instances, reps, seed):
    rng = np.random.default_rng(seed)
    seconds = value = 0.0
    a = np.full(points, 1.0 / points)
    b = np.full(points, 1.0 / points)
    for _ in range(instances):
        x = rng.standard_normal((points, dim))
        y = 0.5 + rng.standard_normal((points, dim))
        start = time.perf_counter()
        for _ in range(reps):
            v = ot.emd2(a, b, ot.dist(x, y, metric=metric))
        seconds += time.perf_counter() - start
        value += v
    report(name, seconds, instances * reps, value / instances)


def report(name, seconds, calls, value):
    print(f"RESULT ot case={name} seconds_per_call={seconds / calls:.6e} value={value:.6f}", flush=True)


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--cases", default="", help="comma-separated substrings selecting cases")
    parser.add_argument("--instances", type=int, default=10)
    parser.add_argument("--reps", type=int, default=5)
    parser.add_argument("--smoke", action="store_true", help="tiny sizes, one call each")
    args = parser.parse_args()
    bins, points = (40, 20) if args.smoke else (500, 200)
    instances, reps = (2, 1) if args.smoke else (args.instances, args.reps)
    selected = [s for s in args.cases.split(",") if s]

    def wanted(name):
        return not selected or any(s in name for s in selected)

    name = f"hist{bins}"
    if wanted(name):
        hist_case(name, bins, instances, reps, seed=1)
    for dim, seed in [(4, 2), (23, 3)]:
        for metric, label in [("euclidean", "euclidean"), ("sqeuclidean", "sqeuclidean")]:
            name = f"pc{points}_d{dim}_{label}"
            if wanted(name):
                cloud_case(name, points, dim, metric, instances, reps, seed)


if __name__ == "__main__":
    main()
