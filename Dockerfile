# One image for the API and the workers: `docker compose up` (see docker-compose.yml and README).
FROM python:3.11-slim

# EGL (Mesa, software) so MuJoCo renders clips headless; curl for the API's healthcheck.
RUN apt-get update \
    && apt-get install -y --no-install-recommends libegl1 libegl-mesa0 libgl1-mesa-dri curl \
    && rm -rf /var/lib/apt/lists/*

ENV PYTHONUNBUFFERED=1 \
    PIP_NO_CACHE_DIR=1 \
    MUJOCO_GL=egl \
    PHIRL_DATA_DIR=/data

WORKDIR /app
# torch first, pinned to the CPU build (a plain `torch` pulls several GB of CUDA), in its own layer.
RUN pip install "torch==2.13.0"
COPY pyproject.toml README.md ./
COPY phirl phirl
COPY backend backend
COPY worker worker
COPY migrations migrations
COPY frontend frontend
# Editable, so backend finds migrations/ and frontend/ beside it as in a checkout.
RUN pip install -e ".[sim,service]"

RUN useradd --create-home --uid 1000 phirl && mkdir -p /data && chown phirl /data
USER phirl
VOLUME ["/data"]
EXPOSE 8000
CMD ["phirl", "api", "--host", "0.0.0.0", "--port", "8000"]
