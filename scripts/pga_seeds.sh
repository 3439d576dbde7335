#!/usr/bin/env bash
# Runs a configuration for several seeds, one after the other, and prints a table:
# whether the best elite reaches the goal, the first generation it did, best fitness,
# coverage, QD score and wall time per seed.
#
# Usage: scripts/pga_seeds.sh [CONFIG] [SEEDS] [OUT_DIR]
#   CONFIG   run configuration (default: configs/point_maze_pga.toml)
#   SEEDS    number of seeds, 0..SEEDS-1 (default: 10)
#   OUT_DIR  where the databases and logs go (default: a new temporary directory)
# Extra arguments for `elites run` can be passed in ELITES_ARGS, e.g.
#   ELITES_ARGS="--workers 2 --set pga.threads=2" scripts/pga_seeds.sh
# ELITES_BIN runs a given `elites` binary instead of building target/release/elites.
set -euo pipefail
cd "$(dirname "$0")/.."
config="${1:-configs/point_maze_pga.toml}"
seeds="${2:-10}"
out="${3:-$(mktemp -d -t elites-seeds.XXXXXX)}"
mkdir -p "$out"
if [ -z "${ELITES_BIN:-}" ]; then
    cargo build --release --locked --bin elites >&2
fi
elites="${ELITES_BIN:-target/release/elites}"
echo "# config $config, $seeds seeds, output in $out, $(nproc) cores" >&2
for ((s = 0; s < seeds; s++)); do
    db="$out/seed$s.sqlite"
    rm -f "$db" "$db-wal" "$db-shm"
    start=$(date +%s.%N)
    # shellcheck disable=SC2086
    "$elites" run --config "$config" --seed "$s" --db "$db" --quiet ${ELITES_ARGS:-} \
        >"$out/seed$s.log" 2>&1
    end=$(date +%s.%N)
    echo "$s $start $end" >>"$out/times.txt"
    echo "seed $s done in $(python3 -c "print(f'{$end - $start:.0f}')") s" >&2
done
python3 - "$out" "$seeds" <<'PY'
import sqlite3, sys
out, seeds = sys.argv[1], int(sys.argv[2])
times = {}
for line in open(f"{out}/times.txt"):
    s, a, b = line.split()
    times[int(s)] = float(b) - float(a)
print(f"{'seed':>4} {'solved':>6} {'first solved gen':>16} {'max fitness':>11} "
      f"{'coverage %':>10} {'qd score':>10} {'generations':>11} {'wall s':>7}")
solved_count = 0
for s in range(seeds):
    db = sqlite3.connect(f"{out}/seed{s}.sqlite")
    rows = db.execute(
        "SELECT generation, solved, max_fitness, coverage, qd_score FROM generations "
        "ORDER BY generation").fetchall()
    last = rows[-1]
    first = next((g for g, solved, *_ in rows if solved), None)
    solved = bool(last[1])
    solved_count += solved
    print(f"{s:>4} {'yes' if solved else 'no':>6} {first if first is not None else '-':>16} "
          f"{last[2]:>11.3f} {last[3]:>10.2f} {last[4]:>10.1f} {len(rows):>11} "
          f"{times.get(s, float('nan')):>7.0f}")
wall = [times[s] for s in range(seeds) if s in times]
print(f"solved {solved_count} of {seeds}; wall time per seed: mean {sum(wall)/len(wall):.0f} s, "
      f"max {max(wall):.0f} s")
PY
