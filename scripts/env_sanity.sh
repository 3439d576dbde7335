#!/usr/bin/env bash
# Learning sanity of the environments: a short PGA-MAP-Elites run on ant_uni (250-step
# episodes), a short mutation-only MAP-Elites run on walker2d_uni (both with the
# feet-contact descriptor) and mutation-only runs on square_maze 6x6 for several seeds, then a table comparing the best fitness of the initial random batch (generation 0,
# the best of `emitter.initial_batch` random policies) with the best after the run, and
# whether the square_maze runs reached the goal.
#
# Usage: scripts/env_sanity.sh [OUT_DIR]
# The random baseline is generation 0: the best (and, in `gen 0 mean`, the mean archive
# fitness) of the initial random policies.
# Environment: ANT_GENERATIONS (default 200), WALKER_GENERATIONS (default 100),
# MAZE_GENERATIONS (default 1000), MAZE_SEEDS (default 5), WORKERS (default 2), ELITES_BIN
# (a given `elites` binary instead of building target/release/elites).
set -euo pipefail
cd "$(dirname "$0")/.."
out="${1:-$(mktemp -d -t elites-sanity.XXXXXX)}"
mkdir -p "$out"
maze_seeds="${MAZE_SEEDS:-5}"
workers="${WORKERS:-2}"
if [ -z "${ELITES_BIN:-}" ]; then
    cargo build --release --locked --bin elites >&2
fi
elites="${ELITES_BIN:-target/release/elites}"
echo "# output in $out, $workers workers, $(nproc) cores" >&2
common=(--workers "$workers" --quiet
    --set archive.cells=256 --set archive.cvt_samples=20000 --set emitter.batch_size=64
    --set emitter.initial_batch=128)
run() {  # name config seed extra...
    local name=$1 config=$2 seed=$3
    shift 3
    local db="$out/$name-seed$seed.sqlite"
    rm -f "$db" "$db-wal" "$db-shm"
    local start end
    start=$(date +%s)
    "$elites" run --config "$config" --seed "$seed" --db "$db" "${common[@]}" "$@" \
        >"$out/$name-seed$seed.log" 2>&1
    end=$(date +%s)
    echo "$name $seed $((end - start))" >>"$out/times.txt"
    echo "$name seed $seed done in $((end - start)) s" >&2
}
: >"$out/times.txt"
# Ant episodes are cut to 250 steps here (QDax's usual ant_uni length) to keep the run short.
# Mutation alone barely moves the ant in such a budget (standing still is a strong local
# optimum under the control cost); the policy gradients of PGA-MAP-Elites do.
run ant_uni configs/qdax/ant_trap.toml 0 --set env.name=ant_uni --set env.episode_length=250 \
    --set descriptor.kind=feet_contact --generations "${ANT_GENERATIONS:-200}"
run walker2d_uni configs/qdax/walker2d.toml 0 --set pga.enabled=false \
    --generations "${WALKER_GENERATIONS:-100}"
for ((s = 0; s < maze_seeds; s++)); do
    run square_maze configs/square_maze.toml "$s" --set descriptor.kind=final_xy \
        --generations "${MAZE_GENERATIONS:-1000}"
done
python3 - "$out" <<'PY'
import sqlite3, sys
out = sys.argv[1]
print(f"{'run':<22} {'gen 0 mean':>10} {'gen 0 best':>10} {'final best':>10} "
      f"{'coverage %':>10} {'solved':>6} {'generations':>11} {'wall s':>6}")
for line in open(f"{out}/times.txt"):
    name, seed, wall = line.split()
    db = sqlite3.connect(f"{out}/{name}-seed{seed}.sqlite")
    rows = db.execute("SELECT generation, solved, max_fitness, coverage, mean_fitness "
                      "FROM generations ORDER BY generation").fetchall()
    first, last = rows[0], rows[-1]
    solved = "-" if name != "square_maze" else ("yes" if any(r[1] for r in rows) else "no")
    print(f"{name + ' seed ' + seed:<22} {first[4]:>10.3f} {first[2]:>10.3f} {last[2]:>10.3f} "
          f"{last[3]:>10.2f} {solved:>6} {len(rows):>11} {wall:>6}")
PY
