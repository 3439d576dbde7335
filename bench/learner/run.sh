#!/usr/bin/env bash
# Learner steps side by side: elites-common's `learner` bench (one TD3 critic update and
# one offspring policy-gradient step, batch 256) against bench/learner/td3_torch.py with one
# thread, then a table of the ratio torch/elites.
# Usage: bench/learner/run.sh
#   ELITES_LEARNER_OUTPUT=FILE  use a saved `--output-format bencher` output instead of
#                               running cargo bench (for re-tabulating)
#   TORCH_ARGS="..."            arguments for td3_torch.py (default "--no-target-update":
#                               the elites critic_step soft-updates no target, as in the
#                               thesis targets move only in the delayed actor step)
set -euo pipefail
. "$(dirname "$0")/../common.sh"
bench_venv bench/.venv-torch bench/learner/requirements.txt
tmp="$(mktemp -d)"
trap 'rm -rf "$tmp"' EXIT
echo "# $(uptime)"
if [ -n "${ELITES_LEARNER_OUTPUT:-}" ]; then
    cp "$ELITES_LEARNER_OUTPUT" "$tmp/elites.txt"
else
    # Our learner step is single-threaded; criterion's bencher lines go to stdout.
    cargo bench -p elites-common --bench learner -- --output-format bencher | tee "$tmp/elites.txt"
fi
# shellcheck disable=SC2086
"$py" bench/learner/td3_torch.py --threads 1 ${TORCH_ARGS:---no-target-update} | tee "$tmp/torch.jsonl"
echo "# $(uptime)"
echo
"$py" bench/compare.py learner "$tmp/elites.txt" "$tmp/torch.jsonl"
