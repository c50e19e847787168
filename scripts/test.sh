#!/usr/bin/env bash
# Run the whole test suite (bootstraps .venv/ first). Extra arguments go to pytest.
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
# shellcheck source=bootstrap.sh
source "$root/scripts/bootstrap.sh"
cd "$root"
ruff check src tests benchmarks
python -m pytest "$@"
