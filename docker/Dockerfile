# Lab container of the grasp-planner REST service.
#
# Build from the repository root (the build context must be the root, see /.dockerignore):
#   docker build -f docker/Dockerfile -t grasp-planner:0.1.0 .
#   docker run --rm -p 8000:8000 grasp-planner:0.1.0
# or: docker compose -f docker/compose.yaml up -d   (see docker/README.md)
#
# Three stages. The builder, on the slim Debian Python, fills a virtualenv at /opt/venv from the
# pinned docker/requirements.txt (manylinux wheels only, so no compiler; one apt package,
# libgomp1), installs the project itself without dependencies, slims the virtualenv
# (docker/slim.py) and compiles the kernels. `root`, on the same base, adds libgomp1, the
# service's unprivileged user and that virtualenv, and removes what the service never runs
# (docker/slim-base.sh). The image is `root`'s file system as one layer (FROM scratch), so what
# was removed from the base does not count in it.
#
# Built and run for real by `make container-test` (docker/smoke.sh, with podman; see
# docker/README.md for a machine without an image registry or behind a TLS-intercepting proxy).

# ---------------------------------------------------------------------------------------------
FROM python:3.11-slim-bookworm AS builder

# Behind a proxy with its own certificate authority, pip must trust it: pass the CA bundle as a
# build-time mount and point pip at it, e.g.
#   podman build -v /etc/ssl/certs/ca-certificates.crt:/run/host-ca.crt:ro \
#       --build-arg PIP_CERT=/run/host-ca.crt ...
# A build argument of the builder stage and a mount: neither is kept in the image.
ARG PIP_CERT

ENV PIP_DISABLE_PIP_VERSION_CHECK=1 \
    PIP_NO_INPUT=1

# Pinocchio's extension (the `hands` extra) links GCC's OpenMP runtime, libgomp1, which the slim
# image lacks: the one system package of the image (about 0.3 MB), in both stages; the builder
# also takes binutils, to strip the wheels' shared objects below, and a C compiler with Python's
# headers for numba's ahead-of-time compiler (docker/aot.py; pycc checks for g++ too; the
# stand-in base's Python is Debian's, whose headers are libpython3.11-dev). They stay in this
# stage. Not pinned to versions: Debian's point releases replace them, and the suite fixes
# their series.
# hadolint ignore=DL3008
RUN apt-get update \
    && apt-get install --yes --no-install-recommends libgomp1 binutils gcc g++ libc6-dev \
    && (python3 -c "import os, sys, sysconfig; sys.exit(not os.path.exists(os.path.join(sysconfig.get_paths()['include'], 'Python.h')))" \
        || apt-get install --yes --no-install-recommends libpython3.11-dev) \
    && rm -rf /var/lib/apt/lists/*

RUN python -m venv /opt/venv
ENV PATH=/opt/venv/bin:$PATH

WORKDIR /src

# Dependencies first: this layer is rebuilt only when the pinned requirements change.
# --only-binary: every pin ships a wheel; fail instead of trying to compile an sdist.
COPY docker/requirements.txt docker/requirements.txt
RUN pip install --no-cache-dir --only-binary=:all: -r docker/requirements.txt

# The project itself (its dependencies are all pinned above, hence --no-deps), with its package
# data (service/static, see [tool.setuptools.package-data] in pyproject.toml).
COPY pyproject.toml README.md ./
COPY planner/ planner/
COPY service/ service/
RUN pip install --no-cache-dir --no-deps . \
    && grasp-planner --help > /dev/null

# The planner's kernels compiled ahead of time (numba.pycc) into planner/_aot_kernels*.so, for
# the signatures the planner's warm-up calls them with: the image then ships neither numba nor
# llvmlite (177 MB), and a worker starts with its kernels loaded (planner/_aot.py). Before the
# slimming below: pycc needs setuptools and numpy's headers. Several minutes.
COPY docker/aot.py docker/
RUN NUMBA_CACHE_DIR=/tmp/numba-aot python -I docker/aot.py \
    && rm -rf /tmp/numba-aot

# What the service never runs: pip and setuptools (nothing installs at run time, the root is
# read-only), numba and llvmlite (the kernels are compiled above), Cython (17 MB: python-fcl
# declares it, its compiled module never imports it), the
# test suites numpy and scipy ship (about 40 MB); then docker/slim.py: the C++ build prefix of
# the Pinocchio wheels less the libraries its Python modules load (about 230 MB of headers, static
# libraries, tools and duplicate copies), the parts of numba, numpy and scipy no module of the
# service imports, the symbol tables of every shared object that still loads stripped (strip is
# binutils, of this stage only), identical copies as links (docker/README.md has the table).
# Then every module of planner/ and service/ is imported (docker/imports.py), the kernels are
# loaded from the ahead-of-time module with numba absent (the warm-up the planning pool's fork
# server runs; it fails if a kernel is missing) and the hand models load as the service loads
# them, URDF and MJCF: a part slim.py removed that is needed fails here.
COPY docker/slim.py docker/imports.py docker/
RUN python -m pip uninstall --yes --quiet pip setuptools Cython numba llvmlite \
    && find /opt/venv/lib/python3.11/site-packages/numpy /opt/venv/lib/python3.11/site-packages/scipy \
       -depth -type d -name tests -exec rm -rf {} + \
    && python -I docker/slim.py /opt/venv/lib/python3.11/site-packages \
    && python -I docker/imports.py \
    && python -I -c "import numpy, scipy.spatial, scipy.optimize, fcl, trimesh, clarabel, pinocchio, service.http.app" \
    && python -I -c "import planner; planner.warm_up()" \
    && grasp-planner hand /opt/venv/lib/python3.11/site-packages/planner/hands/data/demo_hand.urdf \
    && grasp-planner hand /opt/venv/lib/python3.11/site-packages/planner/hands/data/demo_hand.xml

# ---------------------------------------------------------------------------------------------
# The runtime's root file system: the base, libgomp1, the service's user, the virtualenv; then
# docker/slim-base.sh removes what the service never runs (package management, user and disk
# tools, parts of the standard library: about 65 MB) and checks that every program and library
# left still finds the libraries it needs.
FROM python:3.11-slim-bookworm AS root

# libgomp1 for Pinocchio, as in the builder; apt's lists and caches go with it (80 MB on the
# stand-in base, which lacks the official images' apt clean-up hook).
# hadolint ignore=DL3008
RUN apt-get update \
    && apt-get install --yes --no-install-recommends libgomp1 \
    && apt-get clean \
    && rm -rf /var/lib/apt/lists/* /var/cache/apt/*.bin

# Unprivileged user with no home and no login shell. The writable places at run time are /tmp
# and the mesh store's volume, /var/lib/grasp-planner (owned by the user here, so a new volume
# mounted there gets that owner).
RUN groupadd --system --gid 10001 grasp \
    && useradd --system --uid 10001 --gid grasp --no-create-home --home-dir /nonexistent \
       --shell /usr/sbin/nologin grasp \
    && mkdir -p /var/lib/grasp-planner \
    && chown 10001:10001 /var/lib/grasp-planner

COPY --from=builder /opt/venv /opt/venv
COPY docker/slim-base.sh /tmp/slim-base.sh
RUN sh /tmp/slim-base.sh \
    && rm /tmp/slim-base.sh \
    && /opt/venv/bin/python -I -c "import numpy, scipy.spatial, scipy.optimize, fcl, trimesh, clarabel, pinocchio, service.http.app, planner._aot_kernels" \
    && /opt/venv/bin/grasp-planner hand /opt/venv/lib/python3.11/site-packages/planner/hands/data/demo_hand.urdf > /dev/null

# ---------------------------------------------------------------------------------------------
# The image: that root as one layer. What slim-base.sh removed is not in it at all (in a stage
# FROM the base it would still count in the base's layers).
FROM scratch AS runtime

# The whole file system of `root` is the point of this stage (it is the slimmed base).
# hadolint ignore=DL3067
COPY --from=root / /

ARG VERSION=0.1.0
LABEL org.opencontainers.image.title="grasp-planner" \
      org.opencontainers.image.description="Force-closure planning of the n-th finger of a grasp: REST service (FastAPI, uvicorn)." \
      org.opencontainers.image.version="${VERSION}" \
      org.opencontainers.image.licenses="MIT" \
      org.opencontainers.image.base.name="docker.io/library/python:3.11-slim-bookworm"

# HOME and TMPDIR point at /tmp (a tmpfs when the root is read-only, see docker/compose.yaml).
# No numba: the kernels are planner/_aot_kernels*.so, compiled at build time (docker/aot.py).
# GRASP_* are the service settings (service/settings.py); more can be set with -e at run time.
# PATH and LANG as the base image sets them (a FROM scratch stage inherits no ENV).
ENV PATH=/opt/venv/bin:/usr/local/sbin:/usr/local/bin:/usr/sbin:/usr/bin:/sbin:/bin \
    LANG=C.UTF-8 \
    PYTHONUNBUFFERED=1 \
    PYTHONDONTWRITEBYTECODE=1 \
    HOME=/tmp \
    TMPDIR=/tmp \
    GRASP_HOST=0.0.0.0 \
    GRASP_PORT=8000 \
    GRASP_STORE_DIR=/var/lib/grasp-planner/meshes

# The durable mesh store (service/store/durable.py): every uploaded mesh is on disk there before its
# 201. A volume, so that meshes outlive the container (compose.yaml names it).
VOLUME ["/var/lib/grasp-planner"]

WORKDIR /tmp
USER 10001:10001

EXPOSE 8000

# No curl or wget in the image: the stdlib client asks the liveness endpoint.
HEALTHCHECK --interval=30s --timeout=5s --start-period=20s --retries=3 \
    CMD ["python", "-c", "import sys, urllib.request; sys.exit(0 if urllib.request.urlopen('http://127.0.0.1:8000/healthz', timeout=4).status == 200 else 1)"]

# Host and port come from GRASP_HOST / GRASP_PORT (set above, overridable with -e).
CMD ["grasp-planner", "serve"]
