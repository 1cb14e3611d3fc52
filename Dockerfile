# syntax=docker/dockerfile:1
# mocap-service: one image for the API (`mocap serve`) and the workers (`mocap worker`).
# Stage 1 builds a virtual environment with the project installed; stage 2 copies only that
# environment onto a slim runtime and runs as an unprivileged user.

FROM python:3.11-slim AS build
ENV PIP_NO_CACHE_DIR=1 PIP_DISABLE_PIP_VERSION_CHECK=1
RUN apt-get update \
    && apt-get install -y --no-install-recommends build-essential \
    && rm -rf /var/lib/apt/lists/*
RUN python -m venv /opt/venv
WORKDIR /src
COPY pyproject.toml README.md ./
COPY motion motion
COPY schemas schemas
COPY indexer indexer
COPY service service
COPY worker worker
COPY mocap_cli mocap_cli
RUN /opt/venv/bin/pip install --upgrade pip \
    && /opt/venv/bin/pip install . \
    && /opt/venv/bin/mocap --help > /dev/null

# The viewer's three.js, from package-lock.json (served by the API, never from a CDN).
FROM node:20-slim AS viewer
WORKDIR /src
COPY package.json package-lock.json ./
RUN npm ci --no-audit --no-fund

FROM python:3.11-slim AS runtime
# libgomp: OpenMP runtime of faiss-cpu and scikit-learn wheels.
RUN apt-get update \
    && apt-get install -y --no-install-recommends libgomp1 \
    && rm -rf /var/lib/apt/lists/* \
    && groupadd --system --gid 10001 mocap \
    && useradd --system --uid 10001 --gid mocap --home-dir /srv/mocap --create-home mocap \
    && mkdir -p /srv/mocap/data /srv/mocap/library \
    && chown -R mocap:mocap /srv/mocap
COPY --from=build /opt/venv /opt/venv
COPY --from=viewer /src/node_modules /opt/node_modules
ENV PATH=/opt/venv/bin:$PATH \
    MOCAP_NODE_MODULES=/opt/node_modules \
    PYTHONUNBUFFERED=1 \
    NUMBA_CACHE_DIR=/tmp/numba-cache \
    MOCAP_DATA_DIR=/srv/mocap/data \
    MOCAP_INDEX_DIR=/srv/mocap/library/index \
    MOCAP_DATABASE_URL=sqlite:////srv/mocap/data/mocap.db
WORKDIR /srv/mocap
USER mocap
EXPOSE 8000
# The API's liveness route; worker containers turn this check off (docker-compose.yml).
HEALTHCHECK --interval=15s --timeout=3s --start-period=40s --retries=3 \
    CMD ["python", "-c", "import sys, urllib.request; sys.exit(0 if urllib.request.urlopen('http://127.0.0.1:8000/healthz', timeout=2).status == 200 else 1)"]
ENTRYPOINT ["mocap"]
CMD ["serve", "--host", "0.0.0.0", "--port", "8000"]
