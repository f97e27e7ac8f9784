#!/usr/bin/env bash
# Build .venv-ray: a virtualenv of its own for hydra/launcher=ray.
#
# hydra-ray-launcher pulls ray 2.x and pins cloudpickle < 3 (and aiohttp, boto3, ~430 MB), so it does
# not go into .venv: this script installs the project there, editable, with its `ray` extra.
#
#   scripts/ray-venv.sh [VENV]     (default .venv-ray; PYTHON=python3.11 to choose the interpreter)
#
# Idempotent: a stamp file newer than pyproject.toml means nothing to do. Every step is bounded by a
# timeout; an error is one line `ray-venv: <command>: <first error line>` and exit 1.
set -euo pipefail
cd "$(dirname "$0")/.."

VENV=${1:-.venv-ray}
PYTHON=${PYTHON:-python3}
STAMP=$VENV/.installed-stamp
LOG=$(mktemp "${TMPDIR:-/tmp}/ray-venv.XXXXXX.log")   # kept as $VENV/install.log once built

if [[ -f $STAMP && $STAMP -nt pyproject.toml ]]; then
  echo "ray-venv: $VENV up to date"; exit 0
fi
first_err() { grep -m1 -E '^(ERROR|error|E:)' "$LOG" || grep -m1 -v '^\s*$' "$LOG" || echo "(no output)"; }

[[ -x $VENV/bin/python ]] || timeout 120 "$PYTHON" -m venv "$VENV" >"$LOG" 2>&1 \
  || { echo "ray-venv: $PYTHON -m venv $VENV: $(first_err) (log: $LOG)" >&2; exit 1; }
timeout 1200 "$VENV/bin/python" -m pip install --quiet --disable-pip-version-check -e '.[ray]' >"$LOG" 2>&1 \
  || { echo "ray-venv: pip install -e '.[ray]': $(first_err) (log: $LOG)" >&2; exit 1; }
timeout 120 "$VENV/bin/python" -c 'import ray, hydra_plugins.hydra_ray_launcher, nhmr_exp; print("ray", ray.__version__)' >>"$LOG" 2>&1 \
  || { echo "ray-venv: import ray in $VENV: $(first_err) (log: $LOG)" >&2; exit 1; }
mv "$LOG" "$VENV/install.log"
touch "$STAMP"
echo "ray-venv: $VENV ready ($(tail -1 "$VENV/install.log"))"
