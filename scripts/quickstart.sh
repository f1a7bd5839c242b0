#!/usr/bin/env bash
# Fresh machine -> a recorded push dataset: set up, record 4 episodes (1 failure), summarize it.
set -euo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
source "$ROOT/scripts/setup.sh"
cd "$ROOT"
OUT="${1:-data/push}"
"$VENV/bin/vtdata" record --task push --episodes 4 --out "$OUT" --overwrite
"$VENV/bin/vtdata" info "$OUT"
