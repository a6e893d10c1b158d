#!/usr/bin/env bash
# Set up (scripts/setup.sh), then run the whole test suite headless.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh
echo "==> checking the import layering (import-linter contracts in pyproject.toml)"
.venv/bin/lint-imports --no-cache
echo "==> running the test suite"
exec .venv/bin/python -m pytest -q "$@"
