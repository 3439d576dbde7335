#!/usr/bin/env bash
# Signatures and DTW side by side: elites-common's `signature_dtw` bench against
# bench/signature_dtw/signature_dtw_py.py (iisignature 0.24, PyPI fastdtw 0.3.4, a numpy
# DTW), both pinned to core 0 and alternated in rounds so that the machine's drift reaches
# both sides alike;
# then a table of the median seconds per call and the ratios Python/elites.
# Usage: bench/signature_dtw/run.sh
#   ROUNDS=N     rounds of (elites, Python) (default 2)
#   PY_ARGS=".." arguments for signature_dtw_py.py (default "--rounds 5 --budget 0.5")
set -euo pipefail
. "$(dirname "$0")/../common.sh"
# iisignature's setup.py imports numpy: install numpy first, then build without isolation.
bench_venv --no-build-isolation bench/.venv-sigdtw bench/signature_dtw/requirements.txt iisignature fastdtw
tmp="$(mktemp -d)"
trap 'rm -rf "$tmp"' EXIT
cargo bench -p elites-common --bench signature_dtw --no-run 2>&1 | tail -1
echo "# $(uptime)"
for round in $(seq 1 "${ROUNDS:-2}"); do
    taskset -c 0 cargo bench -q -p elites-common --bench signature_dtw 2>/dev/null \
        | grep '^RESULT' | sed "s/^RESULT /elites $round /" | tee -a "$tmp/all.txt"
    # shellcheck disable=SC2086
    taskset -c 0 "$py" bench/signature_dtw/signature_dtw_py.py ${PY_ARGS:---rounds 5 --budget 0.5} \
        | tee "$tmp/py.txt" | grep '^RESULT' | sed "s/^RESULT /python $round /" | tee -a "$tmp/all.txt"
    grep '^INFO' "$tmp/py.txt" >&2
done
echo "# $(uptime)"
echo
"$py" - "$tmp/all.txt" <<'PYEOF'
import statistics, sys
times = {}
for line in open(sys.argv[1]):
    side, _round, kernel, case, secs = line.split()[:5]
    times.setdefault((side, kernel), []).append(float(secs.split("=")[1]))
med = {k: statistics.median(v) for k, v in times.items()}
# signature has two cases under one kernel name: keep them apart by order.
sig = {side: [] for side in ("python", "elites")}
for line in open(sys.argv[1]):
    f = line.split()
    if f[2] == "signature":
        sig[f[0]].append((f[3], float(f[4].split("=")[1])))
def case_median(side, case):
    return statistics.median(s for c, s in sig[side] if c == case)
print(f"| kernel | Python s/call | elites s/call | Python/elites |")
print(f"| --- | --- | --- | --- |")
for label, case in (("signature depth 3, 200x4 (iisignature)", "case=200x4_depth3"),
                    ("signature depth 3, 1000x23 (iisignature)", "case=1000x23_depth3")):
    p, e = case_median("python", case), case_median("elites", case)
    print(f"| {label} | {p:.3e} | {e:.3e} | {p / e:.1f} |")
pairs = [
    ("FastDTW r1 L2, 500x4 (fastdtw vs elites fastdtw)", "fastdtw_l2_r1", "fastdtw_l2_r1"),
    ("FastDTW r10 L2, 500x4 (fastdtw vs elites fastdtw)", "fastdtw_l2_r10", "fastdtw_l2_r10"),
    ("exact DTW L2, 500x4 (fastdtw r1 vs elites exact DTW)", "fastdtw_l2_r1", "dtw_l2"),
    ("exact DTW L2, 500x4 (numpy DTW vs elites exact DTW)", "dtw_l2_numpy", "dtw_l2"),
]
for label, pk, ek in pairs:
    p, e = med[("python", pk)], med[("elites", ek)]
    print(f"| {label} | {p:.3e} | {e:.3e} | {p / e:.0f} |")
PYEOF
