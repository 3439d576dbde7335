#!/usr/bin/env bash
# Archive insertion side by side: elites-common's `archive` bench and its pyribs peer
# bench/archive/archive_pyribs.py.
# Usage: bench/archive/run.sh   (shares the venv bench/.venv with bench/cvt/run.sh)
set -euo pipefail
. "$(dirname "$0")/../common.sh"
bench_venv bench/.venv bench/archive/requirements.txt ribs
echo "# $(uptime)"
cargo bench -p elites-common --bench archive
"$py" bench/archive/archive_pyribs.py
echo "# $(uptime)"
