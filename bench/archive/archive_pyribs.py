"""pyribs peer of the `elites` archive benchmark (common/benches/archive.rs).

Times `CVTArchive.add` of one batch of 128 offspring into an archive of 1000 cells with
500-dimensional measures, float32 everywhere, genomes of 1024 floats, on an archive that
was pre-filled with 1000 random elites. Two input kinds, as on the Rust side:

- `l1_sparse`: centroids are Dirichlet(1, ..., 1) samples (on the simplex); measures are
  occupancy-like histograms: 200 visits spread over a random subset of 10..200 of the 500
  bins, divided by 200 (non-negative, sum 1, at most 200 non-zero bins). pyribs compares
  them with the Minkowski p=1 distance (KD-tree query `p=1`, or sklearn `manhattan`).
- `l2_dense`: centroids and measures uniform in [0, 1]^500, Euclidean distance.

Prints `RESULT <case> key=value ...`; times are seconds per `add` call (median and
minimum over the timed calls).

Usage: bench/.venv/bin/python bench/archive/archive_pyribs.py [--calls N]
"""

import argparse
import statistics
import time

import numpy as np
from ribs.archives import CVTArchive

CELLS = 1000
DIM = 500
BATCH = 128
GENOME = 1024
STEPS = 200


def occupancy(rng, n):
    out = np.zeros((n, DIM), dtype=np.float32)
    for row in out:
        support = rng.choice(DIM, size=rng.integers(10, STEPS + 1), replace=False)
        visits = rng.choice(support, size=STEPS, replace=True)
        np.add.at(row, visits, 1.0)
    return out / STEPS


def inputs(kind, rng, n):
    if kind == "l1_sparse":
        return occupancy(rng, n)
    return rng.random((n, DIM), dtype=np.float32)


def centroids(kind, rng):
    if kind == "l1_sparse":
        return rng.dirichlet(np.ones(DIM), size=CELLS).astype(np.float32)
    return rng.random((CELLS, DIM), dtype=np.float32)


VARIANTS = {
    # name: (kind, nearest_neighbors, extra kwargs)
    "l1_sparse/kd_tree_p1": ("l1_sparse", "scipy_kd_tree", {"kdtree_query_kwargs": {"p": 1}}),
    "l1_sparse/sklearn_manhattan": (
        "l1_sparse",
        "sklearn_nn",
        {"sklearn_nn_kwargs": {"metric": "manhattan", "algorithm": "brute"}},
    ),
    "l2_dense/kd_tree": ("l2_dense", "scipy_kd_tree", {}),
    "l2_dense/brute_force": ("l2_dense", "brute_force", {}),
    "l2_dense/sklearn_brute": (
        "l2_dense",
        "sklearn_nn",
        {"sklearn_nn_kwargs": {"algorithm": "brute"}},
    ),
}


def main():
    parser = argparse.ArgumentParser()
    parser.add_argument("--calls", type=int, default=50)
    parser.add_argument("--variants", default=",".join(VARIANTS))
    args = parser.parse_args()
    for name in args.variants.split(","):
        kind, nn, kwargs = VARIANTS[name]
        rng = np.random.default_rng(0)
        archive = CVTArchive(
            solution_dim=GENOME,
            centroids=centroids(kind, rng),
            ranges=[(0.0, 1.0)] * DIM,
            dtype=np.float32,
            nearest_neighbors=nn,
            **kwargs,
        )
        warm = inputs(kind, rng, CELLS)
        archive.add(
            rng.standard_normal((CELLS, GENOME), dtype=np.float32),
            rng.standard_normal(CELLS, dtype=np.float32),
            warm,
        )
        batches = [
            (
                rng.standard_normal((BATCH, GENOME), dtype=np.float32),
                rng.standard_normal(BATCH, dtype=np.float32),
                inputs(kind, rng, BATCH),
            )
            for _ in range(args.calls + 3)
        ]
        times = []
        for i, (sol, obj, meas) in enumerate(batches):
            t0 = time.perf_counter()
            archive.add(sol, obj, meas)
            dt = time.perf_counter() - t0
            if i >= 3:
                times.append(dt)
        print(
            f"RESULT archive_pyribs/{name} batch={BATCH} cells={CELLS} dim={DIM} "
            f"genome={GENOME} median_seconds={statistics.median(times):.6f} "
            f"min_seconds={min(times):.6f} calls={len(times)} filled={len(archive)}",
            flush=True,
        )


if __name__ == "__main__":
    main()
