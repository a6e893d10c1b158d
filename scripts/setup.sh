#!/usr/bin/env bash
# Set up everything cloudforest needs on a fresh Debian/Ubuntu machine:
# Mesa EGL (headless OpenGL), a virtualenv in .venv, and the package with its
# test, benchmark, viewer and cluster (dask.distributed) extras. Safe to run
# again: each step is skipped when done.
set -euo pipefail
cd "$(dirname "$0")/.."

as_root() { if [ "$(id -u)" = 0 ]; then "$@"; else sudo "$@"; fi; }
apt_install() {
  echo "==> installing system packages: $*"
  as_root apt-get update -qq
  DEBIAN_FRONTEND=noninteractive as_root apt-get install -y -qq "$@" >/dev/null
}

have_egl() {
  ldconfig -p 2>/dev/null | grep -q 'libEGL_mesa.so' && ldconfig -p 2>/dev/null | grep -q 'libGL.so.1' \
    && ls /usr/lib/*/dri/swrast_dri.so >/dev/null 2>&1
}
if ! have_egl; then
  # moderngl's EGL backend also loads libGL.so.1 (libgl1)
  apt_install libegl1 libegl-mesa0 libgl1-mesa-dri libgl1
fi

PY=${PYTHON:-python3}
if [ ! -x .venv/bin/python ]; then
  echo "==> creating virtualenv .venv"
  if ! "$PY" -m venv .venv 2>/dev/null; then
    apt_install python3-venv
    rm -rf .venv
    "$PY" -m venv .venv
  fi
fi
if [ ! -f .venv/.installed ] || [ pyproject.toml -nt .venv/.installed ]; then
  echo "==> installing cloudforest into .venv"
  .venv/bin/python -m pip install -q --upgrade pip 2>&1 | grep -v '^WARNING: Location' || true
  # setuptools tells every editable install with a package-dir mapping (shaders/ is installed as
  # cloudforest_shaders) to mind same-named folders; an informational notice, not a problem.
  PYTHONWARNINGS="ignore:Editable installation" \
    .venv/bin/python -m pip install -q -e ".[test,bench,viewer,cluster]" 2>&1 | grep -v '^WARNING: Location' || true
  .venv/bin/python -c "import shared, server, client, moderngl, trimesh" && touch .venv/.installed
fi
