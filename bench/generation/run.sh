#!/usr/bin/env bash
# PGA-MAP-Elites on PointMaze, one core, side by side: `elites run` with the final-xy
# descriptor (the same task as QDax's pointmaze) and with the occupancy descriptor
# (configs/point_maze_pga.toml), then bench/generation/qdax_pga.py, in ROUNDS rounds that
# alternate the two programs (so that a drifting machine slows both alike); prints ms per
# generation per run, the ratio qdax/elites for final-xy per round and over all rounds'
# generations.
# Usage: bench/generation/run.sh [GENERATIONS]   (default 20; generation 0 and QDax's
#                                                compile generation are not counted)
#   ROUNDS=N                                      rounds (default 2)
#   ELITES_DB_FINAL_XY=DB ELITES_DB_OCCUPANCY=DB  re-use existing run databases instead of
#                                                 running elites (one round)
set -euo pipefail
. "$(dirname "$0")/../common.sh"
gens="${1:-20}"
bench_venv bench/.venv-qdax bench/generation/requirements.txt
tmp="$(mktemp -d)"
trap 'rm -rf "$tmp"' EXIT
echo "# $(uptime)"

run_elites() { # config db
    echo "# elites run --config $1 --generations $((gens + 1)) (taskset -c 0)"
    local t0=$SECONDS
    # --generations counts generation 0 (the initial population), which is not timed.
    taskset -c 0 "${CARGO_TARGET_DIR:-target}/release/elites" run --config "$1" --workers 1 --set pga.threads=1 \
        --generations "$((gens + 1))" --db "$2" --quiet
    echo "# wall $((SECONDS - t0)) s including CVT and generation 0"
}

rounds="${ROUNDS:-2}"
if [ -n "${ELITES_DB_FINAL_XY:-}" ] || [ -n "${ELITES_DB_OCCUPANCY:-}" ]; then
    rounds=1
fi
if [ -z "${ELITES_DB_FINAL_XY:-}" ] || [ -z "${ELITES_DB_OCCUPANCY:-}" ]; then
    cargo build --release --bin elites
fi
args=()
for ((r = 1; r <= rounds; r++)); do
    echo "# round $r of $rounds"
    db_xy="${ELITES_DB_FINAL_XY:-$tmp/final_xy_$r.sqlite}"
    db_occ="${ELITES_DB_OCCUPANCY:-$tmp/occupancy_$r.sqlite}"
    if [ -z "${ELITES_DB_FINAL_XY:-}" ]; then
        run_elites bench/generation/pga_point_maze_final_xy.toml "$db_xy"
    fi
    echo "# qdax_pga.py --generations $gens (taskset -c 0)"
    taskset -c 0 "$py" bench/generation/qdax_pga.py --threads 1 --generations "$gens" 2> "$tmp/qdax.err" \
        | tee "$tmp/qdax_$r.jsonl" || { cat "$tmp/qdax.err" >&2; exit 1; }
    if [ -z "${ELITES_DB_OCCUPANCY:-}" ]; then
        run_elites configs/point_maze_pga.toml "$db_occ"
    fi
    args+=(--final-xy "$db_xy" --occupancy "$db_occ" --qdax "$tmp/qdax_$r.jsonl")
done
echo "# $(uptime)"
echo
python3 bench/compare.py pga "${args[@]}"
