#!/usr/bin/env bash
# Throughput of a study with two runs in flight against the same two runs one after the
# other: two PointMaze PGA-MAP-Elites runs (configs/point_maze_pga.toml, seeds 0 and 1) as
# a study with --concurrent 2 and with --concurrent 1, 2 embedded workers, the same binary,
# ROUNDS alternating rounds. Prints the wall time of each study, the ratio
# (sequential / concurrent: the throughput gain of running two at once) and checks that
# both give every run the same archive digest.
#
# Usage: bench/study/run.sh            (GENERATIONS=100 ROUNDS=2 WORKERS=2 by default)
set -euo pipefail
cd "$(dirname "$0")/../.."
generations="${GENERATIONS:-100}"
rounds="${ROUNDS:-2}"
workers="${WORKERS:-2}"
cargo build --release --locked --bin elites >&2
elites="$PWD/target/release/elites"
dir="$(mktemp -d -t elites-study-bench.XXXXXX)"
trap 'rm -rf "$dir"' EXIT
cat > "$dir/plan.toml" <<PLAN
name = "bench"
base = "$PWD/configs/point_maze_pga.toml"
seeds = [0, 1]
set = { generations = $generations }
PLAN
digests() {  # db -> "seed digest" lines
    "$elites" runs --db "$1" --json | python3 -c '
import json, sys
for r in sorted(json.load(sys.stdin), key=lambda r: r["seed"]):
    print(r["seed"], r["archive_digest"])'
}
echo "# $(nproc) cores, $workers embedded workers, $generations generations per run, $rounds rounds"
total1=0; total2=0
for round in $(seq 1 "$rounds"); do
    for k in 2 1; do
        rm -f "$dir/k$k.sqlite"*
        start=$(date +%s.%N)
        "$elites" study --plan "$dir/plan.toml" --db "$dir/k$k.sqlite" --workers "$workers" \
            --concurrent "$k" >/dev/null 2>"$dir/k$k.log"
        end=$(date +%s.%N)
        t=$(python3 -c "print(f'{$end - $start:.2f}')")
        echo "round $round  --concurrent $k  ${t} s"
        if [ "$k" = 1 ]; then total1=$(python3 -c "print($total1 + $t)"); else total2=$(python3 -c "print($total2 + $t)"); fi
    done
    if [ "$(digests "$dir/k1.sqlite")" != "$(digests "$dir/k2.sqlite")" ]; then
        echo "digests differ between --concurrent 1 and 2:" >&2
        digests "$dir/k1.sqlite" >&2; digests "$dir/k2.sqlite" >&2
        exit 1
    fi
done
python3 -c "print(f'all rounds: --concurrent 1 {$total1:.2f} s, --concurrent 2 {$total2:.2f} s, throughput ratio {$total1 / $total2:.2f}x')"
echo "digests (identical for both):"; digests "$dir/k1.sqlite"
