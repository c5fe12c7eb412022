# Scaled-out deployment: Postgres, Redis, the API and workers (`docker compose up --scale worker=4`).
# Everything reads the same PHIRL_* settings (backend/core/config.py). Set PHIRL_ADMIN_TOKEN in the
# environment or an .env file beside this one; the API bootstraps that admin on first start.
x-phirl: &phirl
  build: .
  image: phirl:latest
  environment:
    PHIRL_DATABASE_URL: postgresql+psycopg://phirl:phirl@postgres:5432/phirl
    PHIRL_BROKER_URL: redis://redis:6379/0
    PHIRL_DATA_DIR: /data
    # Server paths (dataset registration, label import, clip folders) only under the data volume.
    PHIRL_IMPORT_ROOTS: /data
    PHIRL_ADMIN_TOKEN: ${PHIRL_ADMIN_TOKEN:?set PHIRL_ADMIN_TOKEN (any long random string)}
  volumes:
    - data:/data
  restart: unless-stopped

services:
  postgres:
    image: postgres:16
    environment:
      POSTGRES_USER: phirl
      POSTGRES_PASSWORD: phirl
      POSTGRES_DB: phirl
    volumes:
      - pgdata:/var/lib/postgresql/data
    healthcheck:
      test: ["CMD-SHELL", "pg_isready -U phirl -d phirl"]
      interval: 5s
      timeout: 3s
      retries: 20
    restart: unless-stopped

  redis:
    image: redis:7
    healthcheck:
      test: ["CMD", "redis-cli", "ping"]
      interval: 5s
      timeout: 3s
      retries: 20
    restart: unless-stopped

  # Runs the Alembic migrations once; the API and the workers start after it succeeded.
  migrate:
    <<: *phirl
    command: ["phirl", "db", "upgrade"]
    restart: "no"
    depends_on:
      postgres:
        condition: service_healthy

  api:
    <<: *phirl
    # One uvicorn process per core on Postgres (docs/BENCHMARKS.md, issue 4).
    command: ["phirl", "api", "--host", "0.0.0.0", "--port", "8000", "--workers", "2", "--no-access-log"]
    ports:
      - "8000:8000"
    healthcheck:
      test: ["CMD", "curl", "-fsS", "http://localhost:8000/api/health"]
      interval: 10s
      timeout: 3s
      retries: 10
    depends_on:
      migrate:
        condition: service_completed_successfully
      redis:
        condition: service_healthy

  # No name and no ports, so `--scale worker=N` starts N of them. One job per worker process.
  worker:
    <<: *phirl
    command: ["phirl", "worker"]
    healthcheck:
      test: ["CMD-SHELL", "celery -A worker.tasks:app inspect ping --timeout 5 -d celery@$$HOSTNAME"]
      interval: 30s
      timeout: 10s
      retries: 5
    depends_on:
      migrate:
        condition: service_completed_successfully
      redis:
        condition: service_healthy

volumes:
  data:
  pgdata:
