#!/usr/bin/env bash
# Set up, lint, type-check, and run the test suite (the fast default selection; `--slow` adds the slow sweeps).
set -euo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
source "$ROOT/scripts/setup.sh"
cd "$ROOT"
"$VENV/bin/ruff" check .
"$VENV/bin/ruff" format --check .
"$VENV/bin/mypy"  # the packages, as configured in pyproject.toml
"$VENV/bin/python" -m pytest "$@"
