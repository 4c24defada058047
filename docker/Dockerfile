# IMoS service image: CPU torch, non-root, the Anny body cache built at image build, the model
# bundle inside (service/models/default, package data), one uvicorn process, HEALTHCHECK on /readyz.
#
#   docker build -f docker/Dockerfile -t imos-service .      (from the repository root)
#   docker run --rm -p 8000:8000 imos-service
#
# The install steps are the Makefile's (`make serve`, README "Set-up"): the CPU torch wheel first,
# then the package, both from requirements.lock, into a virtual environment (/opt/venv: the same on
# python:3.11-slim and on a plain Debian base, whose system Python pip may not touch).
#
# Build arguments (defaults: what users get):
#   BASE_IMAGE        python:3.11-slim; any image with python3.11 and its venv module, e.g. a local
#                     Debian bookworm made by mmdebstrap (docker/build-local.sh)
#   TORCH_INDEX_URL   where the CPU torch wheel comes from: PyTorch's CPU index
#   TORCH_FIND_LINKS  instead, a folder with the CPU wheel: /wheels, with the build context `wheels`
#                     pointing at it (podman/docker build --build-context wheels=/opt/wheels ...); the
#                     wheel is bind-mounted for the install, never copied into a layer (its own
#                     dependencies still come from the package index)
#   EXTRAS            extras of the package, e.g. "ray" for the Ray Serve image (docker/compose.ray.yaml)
#   BUILD_CA_BUNDLE   a CA bundle for pip behind a TLS-intercepting proxy: /certs/<file>, with the build
#                     context `certs` holding it (--build-context certs=/etc/ssl/certs); not kept in the image
ARG BASE_IMAGE=python:3.11-slim

# The default `wheels` and `certs` contexts: empty (override with --build-context NAME=DIR).
FROM scratch AS wheels
FROM scratch AS certs

FROM ${BASE_IMAGE}
ARG TORCH_INDEX_URL=https://download.pytorch.org/whl/cpu
ARG TORCH_FIND_LINKS=
ARG EXTRAS=
ARG BUILD_CA_BUNDLE=
ENV PYTHONDONTWRITEBYTECODE=1 \
    PYTHONUNBUFFERED=1 \
    PIP_NO_CACHE_DIR=1 \
    PIP_DISABLE_PIP_VERSION_CHECK=1 \
    PATH=/opt/venv/bin:$PATH \
    IMOS_CACHE_DIR=/var/cache/imos \
    IMOS_STORE_DIR=/var/lib/imos/motions \
    IMOS_TORCH_THREADS=1 \
    IMOS_ORT_THREADS=1 \
    OMP_NUM_THREADS=1

RUN useradd --create-home --uid 10001 --shell /usr/sbin/nologin imos \
 && mkdir -p /var/cache/imos /var/lib/imos/motions \
 && chown -R imos:imos /var/cache/imos /var/lib/imos

WORKDIR /app
# Only what the runtime needs (.dockerignore keeps out tests, model_export, data, .venv, .git).
COPY pyproject.toml README.md requirements.lock ./
COPY service ./service
# The `imos` command (its model_export and benchmarks commands say they are not in this image).
COPY imos_cli.py ./
# The Serve config of the Ray image (docker/compose.ray.yaml runs it on the head).
COPY service/deploy/serve.yaml /etc/imos/serve.yaml

# The Makefile's steps, from the same lock: `pip install --upgrade pip`, the CPU torch wheel the lock
# pins, then `pip install .` (non-editable here: the image has no source tree to edit).
RUN --mount=type=bind,from=wheels,target=/wheels --mount=type=bind,from=certs,target=/certs \
    if [ -n "${BUILD_CA_BUNDLE}" ]; then export PIP_CERT="${BUILD_CA_BUNDLE}"; fi \
 && python3 -m venv /opt/venv \
 && pip install -q --upgrade pip \
 && if [ -n "${TORCH_FIND_LINKS}" ]; then \
      pip install -q -c requirements.lock torch --find-links "${TORCH_FIND_LINKS}"; \
    else \
      pip install -q -c requirements.lock torch --index-url "${TORCH_INDEX_URL}"; \
    fi \
 && pip install -q -c requirements.lock ".${EXTRAS:+[${EXTRAS}]}" \
 && rm -rf /app/service /root/.cache

USER imos
WORKDIR /home/imos
# Build the Anny body cache now (1-2 min, ~50 MB kept), not at the first start; check the bundle.
RUN imos body info --json > /dev/null \
 && python -c "from service.config import get_settings; from service.runtime import check_bundle; \
ok, msg = check_bundle(get_settings().model_dir); print('model bundle:', msg); raise SystemExit(0 if ok else 1)"

VOLUME ["/var/lib/imos/motions"]
EXPOSE 8000
# Ready = the model is loaded and warmed (a few seconds after start; the body cache is prebuilt).
# IMOS_PORT: the port it probes, for a container run on another port (docker/build-local.sh).
HEALTHCHECK --interval=15s --timeout=3s --start-period=60s --retries=3 \
  CMD ["python", "-c", "import os, sys, urllib.request; sys.exit(0 if urllib.request.urlopen('http://127.0.0.1:%s/readyz' % os.environ.get('IMOS_PORT', '8000'), timeout=2).status == 200 else 1)"]
CMD ["imos", "serve", "--host", "0.0.0.0", "--port", "8000", "--workers", "1"]
