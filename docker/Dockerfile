# IMoS service image: CPU torch, non-root, the Anny body cache built at image build, the model
# bundle inside (service/models/default, package data), one uvicorn process, HEALTHCHECK on /readyz.
#
#   docker build -f docker/Dockerfile -t imos-service .      (from the repository root)
#   docker run --rm -p 8000:8000 imos-service
#
# The install steps are the Makefile's (`make serve`, README "Set-up"): the CPU torch wheel first,
# then the package. TORCH_INDEX_URL is where the CPU wheel comes from (PyTorch's CPU index).
FROM python:3.11-slim

ARG TORCH_INDEX_URL=https://download.pytorch.org/whl/cpu
ENV PYTHONDONTWRITEBYTECODE=1 \
    PYTHONUNBUFFERED=1 \
    PIP_NO_CACHE_DIR=1 \
    PIP_DISABLE_PIP_VERSION_CHECK=1 \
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

# The Makefile's steps, from the same lock: `pip install --upgrade pip`, the CPU torch wheel the lock
# pins, then `pip install .` (non-editable here: the image has no source tree to edit).
RUN pip install -q --upgrade pip \
 && pip install -q -c requirements.lock torch --index-url "${TORCH_INDEX_URL}" \
 && pip install -q -c requirements.lock . \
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
HEALTHCHECK --interval=15s --timeout=3s --start-period=60s --retries=3 \
  CMD ["python", "-c", "import sys, urllib.request; sys.exit(0 if urllib.request.urlopen('http://127.0.0.1:8000/readyz', timeout=2).status == 200 else 1)"]
CMD ["imos", "serve", "--host", "0.0.0.0", "--port", "8000", "--workers", "1"]
