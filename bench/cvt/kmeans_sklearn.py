"""scikit-learn peer of the `elites` CVT k-means (common/benches/cvt.rs).

Prints one line per run, `RESULT kmeans_sklearn/<case> key=value ...`, times in seconds.
Cases mirror the Rust side: the same shapes and sample distributions (Dirichlet(1, ..., 1)
on the simplex, uniform in [-1, 1]^d), with
`KMeans(n_clusters=k, init="k-means++", n_init=1, max_iter=300, tol=1e-4)`.
float32 samples match the Rust side; float64 is also timed because scikit-learn's
k-means++ upcasts float32 distance blocks to float64 and is slower on float32 input.
`seeding_seconds` is a separate `kmeans_plusplus` call (not part of `seconds`).

Usage: bench/.venv/bin/python bench/cvt/kmeans_sklearn.py [--repeats N] [--cases a,b]
       [--dtype float32,float64] [--max-iter N] [--tol X] [--no-seeding]
"""

import argparse
import time

import numpy as np
from sklearn.cluster import KMeans, kmeans_plusplus

# name: (samples, dim, k, distribution)
CASES = {
    "dirichlet_10000x500_k1000": (10_000, 500, 1000, "dirichlet"),
    "dirichlet_50000x500_k1000": (50_000, 500, 1000, "dirichlet"),
    "uniform_50000x4_k500": (50_000, 4, 500, "uniform"),
}


def samples(n, dim, dist, seed, dtype):
    rng = np.random.default_rng(seed)
    if dist == "dirichlet":
        x = rng.dirichlet(np.ones(dim), size=n)
    else:
        x = rng.uniform(-1.0, 1.0, size=(n, dim))
    return x.astype(dtype)


def run(case, dtype, x, k, rep, args):
    seed_s = float("nan")
    if not args.no_seeding:
        t0 = time.perf_counter()
        kmeans_plusplus(x, n_clusters=k, random_state=rep)
        seed_s = time.perf_counter() - t0
    km = KMeans(
        n_clusters=k,
        init="k-means++",
        n_init=1,
        max_iter=args.max_iter,
        tol=args.tol,
        random_state=rep,
    )
    t0 = time.perf_counter()
    km.fit(x)
    total = time.perf_counter() - t0
    print(
        f"RESULT kmeans_sklearn/{case} dtype={dtype} rep={rep} seconds={total:.4f} "
        f"seeding_seconds={seed_s:.4f} iterations={km.n_iter_} "
        f"inertia={km.inertia_:.6g} max_iter={args.max_iter} tol={args.tol}",
        flush=True,
    )


def main():
    parser = argparse.ArgumentParser()
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--cases", default=",".join(CASES))
    parser.add_argument("--max-iter", type=int, default=300)
    parser.add_argument("--tol", type=float, default=1e-4)
    parser.add_argument("--dtype", default="float32,float64")
    parser.add_argument("--no-seeding", action="store_true")
    args = parser.parse_args()
    for case in args.cases.split(","):
        n, dim, k, dist = CASES[case]
        for dtype in args.dtype.split(","):
            x = samples(n, dim, dist, 0, np.dtype(dtype))
            for rep in range(args.repeats):
                run(case, dtype, x, k, rep, args)


if __name__ == "__main__":
    main()
