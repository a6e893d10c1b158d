# cloudforest-server: REST + websocket streaming of an implicit forest, baking on Mesa's
# software EGL (llvmpipe; no GPU needed). Build from the repository root:
#   docker build -f docker/Dockerfile -t cloudforest-server .
# See docker/README.md.
FROM python:3.11-slim

# Headless OpenGL for the bake workers, as scripts/setup.sh installs it. libgl1 is added
# because glcontext's EGL backend dlopens libGL.so.1 as well as libEGL.so.1, and none of
# the three Mesa packages depends on it (python:3.11-slim has no GL libraries at all).
RUN apt-get update \
 && DEBIAN_FRONTEND=noninteractive apt-get install -y --no-install-recommends \
      libegl1 libegl-mesa0 libgl1-mesa-dri libgl1 \
 && rm -rf /var/lib/apt/lists/*

ENV PYTHONUNBUFFERED=1 \
    PYTHONDONTWRITEBYTECODE=1 \
    PIP_NO_CACHE_DIR=1 \
    PIP_DISABLE_PIP_VERSION_CHECK=1

# Only what the package is built from (no .venv, out/, build/ or caches of the checkout).
WORKDIR /src
COPY pyproject.toml README.md ./
COPY shared ./shared
COPY server ./server
COPY client ./client
COPY shaders ./shaders
RUN pip install .
# Import every module a bake needs from the installed package, outside /src (so the
# copied sources cannot stand in for missing ones): fail the build, not the first bake.
RUN cd / && python -c "import server.app, server.jobs, server.bake.cloud_baker, server.bake.horizon, shared.passes.far_tiles" \
 || { echo "the installed package is incomplete: pyproject.toml [tool.setuptools] packages must list the" \
           "subpackages too (shared.passes, server.bake), or use [tool.setuptools.packages.find]" >&2; exit 1; }

# Run as an unprivileged user; the cache is a volume it owns.
RUN useradd --create-home --uid 10001 --shell /usr/sbin/nologin cloudforest \
 && mkdir -p /cache \
 && chown cloudforest:cloudforest /cache
USER cloudforest
WORKDIR /home/cloudforest
VOLUME ["/cache"]

EXPOSE 8750
HEALTHCHECK --interval=30s --timeout=5s --start-period=20s --retries=3 \
  CMD ["python", "-c", "import sys, urllib.request; sys.exit(0 if urllib.request.urlopen('http://127.0.0.1:8750/api/health', timeout=4).status == 200 else 1)"]

# Extra options (--world, --workers, --cache-size, --log-level) go after the image name
# with `docker run`, or in compose.yaml's `command:`; they replace the defaults below.
ENTRYPOINT ["cloudforest-server"]
CMD ["serve", "--host", "0.0.0.0", "--port", "8750", "--cache", "/cache"]
