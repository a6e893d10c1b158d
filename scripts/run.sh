#!/usr/bin/env bash
# Set up (scripts/setup.sh), then run the main job on the built-in default world:
# a local cloudforest-server on a free loopback port and the viewer, in a window
# when there is a display, otherwise a headless fly-through that writes pictures,
# stats.csv and summary.json to out/flythrough/. Extra arguments go to cloudforest-view.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh
start=$(date +%s)
.venv/bin/cloudforest-view --out "${OUT_DIR:-out}/flythrough" --frames "${FRAMES:-40}" --far "${FAR:-1500}" "$@"
echo "main job finished in $(( $(date +%s) - start )) s"
