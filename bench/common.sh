# Sourced by the runners bench/<topic>/run.sh (bash, `set -euo pipefail` already on):
#   . "$(dirname "$0")/../common.sh"
# Changes to the repository root, so that the runners name every file from there
# (bench/<topic>/..., configs/..., target/release/...).
cd "$(dirname "${BASH_SOURCE[0]}")/.."

# bench_venv [--no-build-isolation] VENV REQUIREMENTS [MODULE...]
# Creates the venv VENV (e.g. bench/.venv-ot; gitignored) and installs REQUIREMENTS into
# it when VENV/bin/python is missing or, given MODULEs, when one of them does not import.
# --no-build-isolation: for sdists whose setup.py imports numpy; installs the file's
# `numpy==` pin with setuptools and wheel first, then the file without build isolation.
# Sets `py` to VENV/bin/python.
bench_venv() {
    local isolation=1
    if [ "$1" = --no-build-isolation ]; then
        isolation=0
        shift
    fi
    local venv="$1" requirements="$2"
    shift 2
    local modules
    modules="$(IFS=,; echo "$*")"
    if [ ! -x "$venv/bin/python" ] || { [ -n "$modules" ] && ! "$venv/bin/python" -c "import $modules" 2>/dev/null; }; then
        python3 -m venv "$venv"
        if [ "$isolation" = 1 ]; then
            "$venv/bin/pip" install --quiet -r "$requirements"
        else
            "$venv/bin/pip" install --quiet "$(grep '^numpy==' "$requirements")" setuptools wheel
            "$venv/bin/pip" install --quiet --no-build-isolation -r "$requirements"
        fi
    fi
    py="$venv/bin/python"
}
