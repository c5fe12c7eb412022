"""docker-compose.yml and the Dockerfile agree with the code (no Docker daemon needed).

This machine has no Docker daemon, so the images are not built here; these checks catch what
breaks a deployment silently: a setting name the code does not read, a package the image does not
copy, a worker that cannot be scaled, a service without a healthcheck.
"""

from pathlib import Path

import yaml

from backend.core.config import Settings

ROOT = Path(__file__).resolve().parents[1]
COMPOSE = yaml.safe_load((ROOT / "docker-compose.yml").read_text())
DOCKERFILE = (ROOT / "Dockerfile").read_text()


def test_services_and_healthchecks() -> None:
    services = COMPOSE["services"]
    assert set(services) == {"postgres", "redis", "migrate", "api", "worker"}
    for name in ("postgres", "redis", "api", "worker"):
        assert "healthcheck" in services[name], name
    assert services["migrate"]["command"] == ["phirl", "db", "upgrade"]
    for name in ("api", "worker"):
        assert services[name]["depends_on"]["migrate"]["condition"] == "service_completed_successfully"


def test_workers_scale_and_share_settings_and_data() -> None:
    services = COMPOSE["services"]
    worker, api = services["worker"], services["api"]
    assert "container_name" not in worker and "ports" not in worker  # --scale worker=N works
    assert worker["command"] == ["phirl", "worker"]
    assert worker["environment"] == api["environment"]
    assert worker["volumes"] == api["volumes"] == ["data:/data"]
    env = api["environment"]
    assert env["PHIRL_DATA_DIR"] == "/data"
    assert (
        env["PHIRL_DATABASE_URL"].startswith("postgresql+psycopg://")
        and "@postgres:" in env["PHIRL_DATABASE_URL"]
    )
    assert env["PHIRL_BROKER_URL"].startswith("redis://redis:")
    fields = {f"PHIRL_{name.upper()}" for name in Settings.model_fields}
    assert set(env) <= fields, set(env) - fields  # every variable is one the code reads


def test_the_image_holds_every_package_and_what_they_read_beside_them() -> None:
    for folder in ("phirl", "backend", "worker", "migrations", "frontend"):
        assert f"COPY {folder} {folder}" in DOCKERFILE, folder
    assert 'pip install "torch==2.13.0"' in DOCKERFILE  # the CPU build, not the CUDA one
    assert 'pip install -e ".[sim,service]"' in DOCKERFILE
    assert "MUJOCO_GL=egl" in DOCKERFILE
