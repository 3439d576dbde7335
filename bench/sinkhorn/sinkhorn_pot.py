"""POT peer of common/benches/sinkhorn.rs: times ot.sinkhorn2 on identically
distributed inputs (numpy default_rng; the same recipe, not the same numbers).

500 occupancy bins with centroids uniform in [-1, 1]^6, Euclidean ground cost,
reg 0.05, stopThr 1e-9, numItermax 1000 (POT's sinkhorn_knopp):

- dense_dense: two Dirichlet(1) histograms;
- sparse_dense: a query with 100 nonzero bins (uniform random support,
  Dirichlet(1) weights) against a Dirichlet(1) histogram (full 500-bin vectors,
  as a caller would pass them);
- nearest_batch: brute-force nearest of sparse queries (30..=200 bins) among 1000
  Dirichlet(1) centroids, timed on --batch-queries queries x --batch-centroids
  centroids and extrapolated to 128 x 1000 (POT has no pruned search).

Prints `RESULT sinkhorn_pot case=<case> seconds_per_call=<s> ...` lines.
"""

import argparse
import time
import warnings

import numpy as np
import ot

BINS = 500
DIM = 6
CFG = dict(reg=0.05, numItermax=1000, stopThr=1e-9)


def dirichlet(rng, n):
    return rng.dirichlet(np.ones(n))


def sparse(rng, n, k):
    h = np.zeros(n)
    h[rng.choice(n, size=k, replace=False)] = dirichlet(rng, k)
    return h


def sinkhorn2(a, b, m):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return float(ot.sinkhorn2(a, b, m, CFG["reg"], method="sinkhorn",
                                  numItermax=CFG["numItermax"], stopThr=CFG["stopThr"]))


def main():
    p = argparse.ArgumentParser()
    p.add_argument("--pairs", type=int, default=10)
    p.add_argument("--batch-queries", type=int, default=2)
    p.add_argument("--batch-centroids", type=int, default=20)
    p.add_argument("--seed", type=int, default=20240615)
    args = p.parse_args()
    rng = np.random.default_rng(args.seed)
    pts = rng.uniform(-1.0, 1.0, size=(BINS, DIM))
    m = ot.dist(pts, pts, metric="euclidean")
    for case in ["dense_dense", "sparse_dense"]:
        inputs = []
        for _ in range(args.pairs):
            a = dirichlet(rng, BINS) if case == "dense_dense" else sparse(rng, BINS, 100)
            inputs.append((a, dirichlet(rng, BINS)))
        sinkhorn2(*inputs[0], m)  # warm-up
        t = time.perf_counter()
        for a, b in inputs:
            sinkhorn2(a, b, m)
        s = (time.perf_counter() - t) / args.pairs
        print(f"RESULT sinkhorn_pot case={case} bins={BINS} seconds_per_call={s:.4e}", flush=True)
    cents = [dirichlet(rng, BINS) for _ in range(args.batch_centroids)]
    qs = [sparse(rng, BINS, int(rng.integers(30, 201))) for _ in range(args.batch_queries)]
    t = time.perf_counter()
    for q in qs:
        int(np.argmin([sinkhorn2(q, c, m) for c in cents]))
    s = time.perf_counter() - t
    per_eval = s / (args.batch_queries * args.batch_centroids)
    print(f"RESULT sinkhorn_pot case=nearest_batch queries=128 centroids=1000 bins={BINS} "
          f"seconds_per_call={per_eval * 128 * 1000:.4e} "
          f"seconds_per_query={per_eval * 1000:.4e} extrapolated_from="
          f"{args.batch_queries}x{args.batch_centroids} seconds_per_eval={per_eval:.4e}", flush=True)


if __name__ == "__main__":
    main()
