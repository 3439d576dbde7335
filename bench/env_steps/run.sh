#!/usr/bin/env bash
# Environment steps per second side by side, one thread on one core: elites-common's
# `env_steps` bench against bench/env_steps/gymnasium_steps.py (Gymnasium with MuJoCo), in
# ROUNDS rounds that alternate the two (so that a drifting machine slows both alike), then
# a table of steps/s per side and the ratio elites/gymnasium per pair and round.
# Usage: bench/env_steps/run.sh
#   ROUNDS=N                 rounds (default 2)
#   ELITES_BENCH_SECONDS=S   wall-time budget per environment (and Gymnasium variant),
#                            default 10
#   ELITES_BENCH_ENVS=a,b    elites environments (default ant,walker2d_uni), paired by
#   GYM_ENVS=A,B             position with these Gymnasium ids (default Ant-v5,Walker2d-v5)
#   GYM_ARGS="..."           more arguments for gymnasium_steps.py (e.g. --reseed)
#   CPU=N                    the core both sides are pinned to (default 0)
set -euo pipefail
. "$(dirname "$0")/../common.sh"
bench_venv bench/.venv-gym bench/env_steps/requirements.txt
rounds="${ROUNDS:-2}"
seconds="${ELITES_BENCH_SECONDS:-10}"
elites_envs="${ELITES_BENCH_ENVS:-ant,walker2d_uni}"
gym_envs="${GYM_ENVS:-Ant-v5,Walker2d-v5}"
cpu="${CPU:-0}"
IFS=, read -r -a ours <<<"$elites_envs"
IFS=, read -r -a theirs <<<"$gym_envs"
if [ "${#ours[@]}" -ne "${#theirs[@]}" ]; then
    echo "ELITES_BENCH_ENVS ($elites_envs) and GYM_ENVS ($gym_envs) must pair up one to one" >&2
    exit 2
fi
pairs=""
for i in "${!ours[@]}"; do
    pairs="${pairs:+$pairs,}${ours[$i]}=${theirs[$i]}"
done
tmp="$(mktemp -d)"
trap 'rm -rf "$tmp"' EXIT

# Build once, outside the rounds, so that no compilation lands in a measurement.
cargo bench -p elites-common --bench env_steps --no-run
echo "# $(uptime)"
round_args=()
for r in $(seq 1 "$rounds"); do
    echo "# round $r: elites $elites_envs (taskset -c $cpu)"
    ELITES_BENCH_ENVS="$elites_envs" ELITES_BENCH_SECONDS="$seconds" \
        taskset -c "$cpu" cargo bench -p elites-common --bench env_steps | tee "$tmp/elites.$r.txt"
    echo "# round $r: gymnasium $gym_envs (taskset -c $cpu)"
    # shellcheck disable=SC2086
    taskset -c "$cpu" "$py" bench/env_steps/gymnasium_steps.py --envs "$gym_envs" --seconds "$seconds" ${GYM_ARGS:-} \
        | tee "$tmp/gym.$r.txt"
    echo "# $(uptime)"
    round_args+=(--round "$tmp/elites.$r.txt" "$tmp/gym.$r.txt")
done
echo
"$py" bench/compare.py env_steps --pairs "$pairs" "${round_args[@]}"
