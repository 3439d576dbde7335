#!/usr/bin/env bash
# k-means side by side: elites-common's `cvt` bench (once per case) and its scikit-learn
# peer bench/cvt/kmeans_sklearn.py, the 10,000-sample case also with one OpenBLAS thread.
# Usage: bench/cvt/run.sh   (shares the venv bench/.venv with bench/archive/run.sh)
set -euo pipefail
. "$(dirname "$0")/../common.sh"
bench_venv bench/.venv bench/cvt/requirements.txt sklearn
echo "# $(uptime)"
ELITES_BENCH_ONCE=1 cargo bench -p elites-common --bench cvt
"$py" bench/cvt/kmeans_sklearn.py --repeats 1
OPENBLAS_NUM_THREADS=1 "$py" bench/cvt/kmeans_sklearn.py --repeats 1 --cases dirichlet_10000x500_k1000
echo "# $(uptime)"
