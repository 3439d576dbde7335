#!/usr/bin/env bash
# Sinkhorn distance: elites (common/benches/sinkhorn.rs) vs POT ot.sinkhorn2
# (bench/sinkhorn/sinkhorn_pot.py), alternating rounds, each pinned to CPU 0 (one thread).
# Usage: bench/sinkhorn/run.sh [rounds] (default 3). ELITES_SINKHORN_QUERIES (default 128)
# sets the Rust batch size; POT's batch time is extrapolated from a few evaluations.
set -euo pipefail
. "$(dirname "$0")/../common.sh"
rounds="${1:-3}"
bench_venv bench/.venv-sinkhorn bench/sinkhorn/requirements.txt
cargo bench -p elites-common --bench sinkhorn --no-run 2>/dev/null
bin=$(cargo bench -p elites-common --bench sinkhorn --no-run --message-format=json 2>/dev/null |
    sed -n 's/.*"executable":"\([^"]*sinkhorn[^"]*\)".*/\1/p' | tail -1)
out=$(mktemp)
echo "# $(uptime)"
for r in $(seq "$rounds"); do
    taskset -c 0 "$bin" --bench | tee -a "$out"
    taskset -c 0 env OPENBLAS_NUM_THREADS=1 OMP_NUM_THREADS=1 "$py" bench/sinkhorn/sinkhorn_pot.py \
        --seed $((20240615 + r)) | tee -a "$out"
done
echo "# $(uptime)"
# Median seconds_per_call per case and side, and the POT/elites ratio.
python3 - "$out" <<'PY'
import re, statistics, sys
t = {}
for line in open(sys.argv[1]):
    # The batch compares per query (POT's is extrapolated, the Rust one may be smaller).
    key = "seconds_per_query" if "case=nearest_batch" in line else "seconds_per_call"
    m = re.match(r"RESULT (sinkhorn|sinkhorn_pot) case=(\S+).*" + key + r"=(\S+)", line)
    if m:
        t.setdefault((m[2], m[1]), []).append(float(m[3]))
for case in ["dense_dense", "sparse_dense", "nearest_batch"]:
    e, p = t.get((case, "sinkhorn")), t.get((case, "sinkhorn_pot"))
    if e and p:
        e, p = statistics.median(e), statistics.median(p)
        print(f"RATIO sinkhorn case={case} elites={e:.4e} pot={p:.4e} pot_over_elites={p / e:.1f}")
PY
rm -f "$out"
