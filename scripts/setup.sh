#!/usr/bin/env bash
# Create .venv with Python 3.12 and install vtdata with its dev tools. Safe to run again:
# it reinstalls only when pyproject.toml changed. Source it to get $VTDATA_PY and MENAGERIE_ROOT.
set -euo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
VENV="${VTDATA_VENV:-$ROOT/.venv}"

is_py312() { "$1" -c 'import sys; sys.exit(0 if sys.version_info[:2] == (3, 12) else 1)' >/dev/null 2>&1; }

find_python() {
  local cand
  for cand in "${PYTHON:-}" python3.12 python3 python; do
    if [ -n "$cand" ] && command -v "$cand" >/dev/null 2>&1 && is_py312 "$cand"; then
      command -v "$cand"; return 0
    fi
  done
  if command -v pyenv >/dev/null 2>&1; then
    for cand in $(pyenv versions --bare 2>/dev/null | grep -E '^3\.12(\.|$)' | sort -V -r); do
      cand="$(pyenv root)/versions/$cand/bin/python"
      if [ -x "$cand" ] && is_py312 "$cand"; then echo "$cand"; return 0; fi
    done
  fi
  if command -v uv >/dev/null 2>&1; then
    cand="$(uv python find 3.12 2>/dev/null || true)"
    if [ -z "$cand" ]; then uv python install 3.12 >&2 && cand="$(uv python find 3.12)"; fi
    if [ -n "$cand" ] && is_py312 "$cand"; then echo "$cand"; return 0; fi
  fi
  return 1
}

if [ ! -x "$VENV/bin/python" ] || ! is_py312 "$VENV/bin/python"; then
  PY="$(find_python)" || { echo "setup: Python 3.12 is required (lerobot 0.6 needs it). Install it (python3.12, pyenv or uv) or set PYTHON=/path/to/python3.12." >&2; exit 1; }
  echo "setup: creating $VENV with $PY" >&2
  rm -rf "$VENV"
  "$PY" -m venv "$VENV"
fi

STAMP="$VENV/.vtdata-installed"
WANT="$(cat "$ROOT/pyproject.toml" "$ROOT/plugins/lerobot_env_vtdata/pyproject.toml" | sha256sum | cut -d' ' -f1)"
if [ ! -f "$STAMP" ] || [ "$(cat "$STAMP")" != "$WANT" ]; then
  echo "setup: installing vtdata and its dependencies (first time: a few minutes)" >&2
  "$VENV/bin/python" -m pip install -q --upgrade pip >&2
  "$VENV/bin/python" -m pip install -q -e "$ROOT[dev,ray,train]" -e "$ROOT/plugins/lerobot_env_vtdata" >&2
  echo "$WANT" > "$STAMP"
fi

# Offline machines keep a Menagerie mirror beside the checkout; elsewhere mujoco_menagerie downloads.
if [ -z "${MENAGERIE_ROOT:-}" ] && [ -d "$ROOT/../shared/menagerie" ]; then
  export MENAGERIE_ROOT="$(cd "$ROOT/../shared/menagerie" && pwd)"
fi
export MUJOCO_GL="${MUJOCO_GL:-egl}"
export VTDATA_PY="$VENV/bin/python"
