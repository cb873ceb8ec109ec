#!/usr/bin/env bash
# One-time (idempotent) set-up of a fresh clone: a .venv with torch first, then the project.
# Re-running is cheap: it reinstalls only when pyproject.toml changed.
set -euo pipefail
cd "$(dirname "$0")/.."
PY=${PYTHON:-python3}
if ! command -v dot >/dev/null 2>&1; then
  # Graphviz renders `cell tree --format svg|png`; everything else works without it.
  if [ "$(id -u)" = 0 ] && command -v apt-get >/dev/null 2>&1; then
    (apt-get update -qq && apt-get install -y -qq graphviz) >/dev/null 2>&1 \
      || echo "setup: could not install graphviz; 'cell tree --format svg|png' will be unavailable" >&2
  else
    echo "setup: install Graphviz ('dot') for 'cell tree --format svg|png'" >&2
  fi
fi
if [ ! -x .venv/bin/python ]; then
  echo "setup: creating .venv" >&2
  "$PY" -m venv .venv
fi
# pip as configured here warns about every missing local index folder; keep real errors, drop that noise
pipq() { .venv/bin/pip install -q --disable-pip-version-check "$@" 2>&1 | { grep -v "is ignored: it is neither" || true; } >&2; }
stamp=.venv/.harnesscell-installed
want=$(sha256sum pyproject.toml | cut -c1-16)
if [ ! -f "$stamp" ] || [ "$(cat "$stamp")" != "$want" ]; then
  if ! .venv/bin/python -c "import torch, torchvision" >/dev/null 2>&1; then
    echo "setup: installing torch + torchvision (first time: a few minutes)" >&2
    pipq torch==2.14.1 torchvision==0.29.1
  fi
  echo "setup: installing harnesscell and its dependencies" >&2
  pipq -e '.[dev]'
  # The instance stage's compiled loops, compiled once here (≈ 5 s) rather than in the first run's first photo.
  .venv/bin/python -c "from perception._kernels import warm_up; warm_up()"
  echo "$want" > "$stamp"
fi
