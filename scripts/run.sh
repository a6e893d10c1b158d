#!/usr/bin/env bash
# Set up (scripts/setup.sh), then run the main job on the built-in default world.
# For now the main job bakes and renders every species preset to out/.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh
exec .venv/bin/python -m server.main_job --out "${OUT_DIR:-out}" "$@"
