#!/usr/bin/env bash
# Exact optimal transport side by side: elites-common's `ot` bench (network simplex)
# against bench/ot/ot_pot.py (POT's ot.emd2), both pinned to CPU 0, in alternating rounds,
# then the ratio POT/elites of the median seconds per call for each case.
# Usage: bench/ot/run.sh [ROUNDS]   (default 3)
#   ELITES_BENCH_CASES=a,b   substrings selecting cases (both sides)
set -euo pipefail
. "$(dirname "$0")/../common.sh"
rounds="${1:-3}"
bench_venv bench/.venv-ot bench/ot/requirements.txt
# Build once; cargo prints the bench executable as a compiler-artifact message.
bin="$(cargo bench -p elites-common --bench ot --no-run --message-format=json 2>/dev/null |
    "$py" -c 'import json, sys
for line in sys.stdin:
    msg = json.loads(line)
    if msg.get("reason") == "compiler-artifact" and msg["target"]["name"] == "ot" and msg.get("executable"):
        print(msg["executable"])')"
tmp="$(mktemp -d)"
trap 'rm -rf "$tmp"' EXIT
echo "# $(uptime)"
for r in $(seq 1 "$rounds"); do
    echo "# round $r"
    taskset -c 0 "$bin" --bench | tee -a "$tmp/elites.txt"
    taskset -c 0 "$py" bench/ot/ot_pot.py --cases "${ELITES_BENCH_CASES:-}" | tee -a "$tmp/pot.txt"
done
echo "# $(uptime)"
echo
"$py" - "$tmp/elites.txt" "$tmp/pot.txt" <<'PY'
import statistics, sys

def load(path):
    times = {}
    for line in open(path):
        if line.startswith("RESULT ot "):
            kv = dict(f.split("=", 1) for f in line.split()[2:])
            times.setdefault(kv["case"], []).append(float(kv["seconds_per_call"]))
    return {k: statistics.median(v) for k, v in times.items()}

ours, pot = load(sys.argv[1]), load(sys.argv[2])
print(f"{'case':<24} {'elites s/call':>14} {'POT s/call':>14} {'POT/elites':>10}")
for case in ours:
    if case in pot:
        print(f"{case:<24} {ours[case]:>14.3e} {pot[case]:>14.3e} {pot[case] / ours[case]:>10.2f}")
PY
