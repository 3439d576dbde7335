#!/usr/bin/env bash
# Runs the CVT and archive benchmarks of elites-common and their Python peers.
# Usage: bench/run.sh [cvt|archive|all]   (default: all)
set -euo pipefail
cd "$(dirname "$0")/.."
what="${1:-all}"
venv=bench/.venv
if [ ! -x "$venv/bin/python" ]; then
    python3 -m venv "$venv"
    "$venv/bin/pip" install --quiet -r bench/requirements.txt
fi
py="$venv/bin/python"
echo "# $(uptime)"
if [ "$what" = cvt ] || [ "$what" = all ]; then
    ELITES_BENCH_ONCE=1 cargo bench -p elites-common --bench cvt
    "$py" bench/kmeans_sklearn.py --repeats 1
    OPENBLAS_NUM_THREADS=1 "$py" bench/kmeans_sklearn.py --repeats 1 --cases dirichlet_10000x500_k1000
fi
if [ "$what" = archive ] || [ "$what" = all ]; then
    cargo bench -p elites-common --bench archive
    "$py" bench/archive_pyribs.py
fi
echo "# $(uptime)"
