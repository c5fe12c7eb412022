"""Service settings, from ``PHIRL_*`` environment variables (pydantic-settings)."""

from __future__ import annotations

import os
import re
from functools import lru_cache
from pathlib import Path
from typing import TYPE_CHECKING, Literal

from pydantic import Field, ValidationError, field_validator
from pydantic_settings import BaseSettings, SettingsConfigDict

if TYPE_CHECKING:
    from phirl.labels.vlm import VLMConfig


_PUBLIC_URL = re.compile(r"https?://[^\s/?#]+(/[^\s?#]*)?")


class Settings(BaseSettings):
    """Everything the service reads from its environment; names are part of the user interface."""

    model_config = SettingsConfigDict(env_prefix="PHIRL_", env_file=".env", extra="ignore")

    #: Clips, uploads, registered datasets and artefacts live here.
    data_dir: Path = Path("data")
    #: Where people reach the app: the host of every sign-in link the command line prints
    #: (``phirl seed``, ``phirl accounts add|token``; their ``--url`` overrides it). Set it when
    #: the service is reached by another name than this machine's loopback, e.g.
    #: ``https://phirl.lab.example``.
    public_url: str = "http://127.0.0.1:8000"
    #: SQLAlchemy URL; default a SQLite file under the data dir. Postgres:
    #: ``postgresql+psycopg://user@host:5432/db``.
    database_url: str | None = None
    #: Bootstraps the first admin when the database has none (the token itself, kept hashed).
    #: At least 16 characters (a guessable admin token is the whole service's): e.g.
    #: ``python3 -c "import secrets; print('phirl_' + secrets.token_urlsafe(32))"``.
    admin_token: str | None = Field(default=None, min_length=16)
    #: Folders whose files may be named by server path (dataset registration, label import, clip
    #: folders), separated by the OS's path separator (``:``). Empty: any path the service can
    #: read (a single-user machine). Set it wherever others can call the API: a path outside them
    #: is refused with the same answer whether or not it exists, so nobody can probe the disk.
    import_roots: str = ""
    #: Largest accepted upload, in megabytes (MiB); refused from its declared size, before reading.
    max_upload_mb: int = Field(default=512, ge=1)
    #: Most data a dataset file may declare (every array's uncompressed size, summed), in GiB:
    #: checked from the file's metadata before it is read (a small file can declare terabytes).
    max_dataset_gb: int = Field(default=4, ge=1)
    #: SQLite only: FULL (default) syncs every commit, so an acknowledged label survives an OS crash
    #: or power loss; NORMAL syncs at checkpoints only (survives a killed process). Measured cost:
    #: docs/BENCHMARKS.md, "Label load".
    sqlite_synchronous: Literal["FULL", "NORMAL"] = "FULL"
    #: Dataset files up to this size (MiB) are registered inside the request (201); larger ones by
    #: a background ``import`` job on a worker (202: the dataset is ``importing`` until it ends).
    import_inline_mb: float = Field(default=8.0, ge=0)
    #: Largest body of a label import (inline reference-format labels), in MiB. The JSON is parsed
    #: on the event loop (about 0.1 s per MiB): larger sets import from a server path.
    max_import_mb: int = Field(default=16, ge=1)
    #: Largest body of any other JSON route, in KiB (label submits: 16 KiB, fixed).
    max_body_kb: int = Field(default=1024, ge=1)
    #: Celery broker; default a SQLite file under the data dir (kombu's SQLAlchemy transport, the
    #: embedded set-up). ``redis://host:6379/0`` or ``amqp://...`` for a real broker.
    broker_url: str | None = None
    #: A running job whose worker has not written a heartbeat for this long is taken back and
    #: queued again (its run resumes from its last checkpoint). The reapers look every quarter of
    #: it, so a dead worker's job is running at most 1.25x this long (default: under a minute).
    job_stale_s: float = Field(default=45.0, gt=0)
    #: Attempts before a job whose workers keep dying fails for good.
    job_max_attempts: int = Field(default=3, ge=1)
    #: Workers train a tiny run before taking jobs (about 2 s at start), so that their first job
    #: does not pay for lazy set-up.
    worker_warmup: bool = True
    #: Cores one job may use: the processes its robosuite envs run in. 0: what this machine or
    #: container allows (CPU affinity, capped by a cgroup quota), shared out over the worker's
    #: ``--concurrency``. Set it when several workers share a machine.
    worker_cores: int = Field(default=0, ge=0)
    #: The worker's niceness (added at start; its jobs' processes inherit it): background work
    #: (training, imports) yields the cores to the API, so labelling stays fast on the one machine
    #: ``phirl up`` runs on. 0 keeps the scheduler's default.
    worker_nice: int = Field(default=10, ge=0, le=19)
    #: Online PHIRL's ``vlm`` annotator: an OpenAI-compatible API base URL (``http://host:8001/v1``,
    #: vLLM or Ollama serving the user's own model); unset means jobs cannot ask for it.
    vlm_url: str | None = None
    #: The model name that server knows.
    vlm_model: str | None = None
    #: Its bearer token, if it wants one.
    vlm_api_key: str | None = None
    #: Prompt template (``{task}``, ``{count}``); default ``phirl.labels.vlm.DEFAULT_PROMPT``.
    vlm_prompt: str | None = None
    #: Words for the task in the prompt.
    vlm_task: str = "grasp the cube and lift it"

    def vlm_config(self) -> VLMConfig | None:
        """The VLM endpoint as the core's ``VLMConfig``, or None when not configured."""
        from phirl.labels.vlm import DEFAULT_PROMPT, VLMConfig

        if not self.vlm_url or not self.vlm_model:
            return None
        return VLMConfig(
            url=self.vlm_url,
            model=self.vlm_model,
            api_key=self.vlm_api_key,
            prompt=self.vlm_prompt or DEFAULT_PROMPT,
            task=self.vlm_task,
        )

    @property
    def roots(self) -> list[Path]:
        """``import_roots`` as resolved folders (empty: no restriction)."""
        return [Path(r).expanduser().resolve() for r in self.import_roots.split(os.pathsep) if r.strip()]

    @property
    def resolved_database_url(self) -> str:
        """The database URL, defaulting to ``sqlite:///DATA_DIR/phirl.db``."""
        if self.database_url:
            return self.database_url
        return f"sqlite:///{(self.data_dir / 'phirl.db').resolve()}"

    @field_validator("public_url")
    @classmethod
    def _http_url(cls, value: str) -> str:
        if not _PUBLIC_URL.fullmatch(value):
            raise ValueError("an http(s) address such as https://phirl.lab.example, without ? or #")
        return value.rstrip("/")

    @property
    def resolved_broker_url(self) -> str:
        """The broker URL, defaulting to ``sqla+sqlite:///DATA_DIR/broker.db``."""
        if self.broker_url:
            return self.broker_url
        return f"sqla+sqlite:///{(self.data_dir / 'broker.db').resolve()}"


#: Settings whose values an error message must not show.
_SECRET = frozenset({"admin_token", "database_url", "broker_url", "vlm_api_key"})


class SettingsError(ValueError):
    """A ``PHIRL_*`` variable (or ``.env`` line) the service cannot use; says which and why."""


def load_settings(**overrides: object) -> Settings:
    """Settings from the environment (``overrides`` win); :class:`SettingsError` naming each bad variable."""
    try:
        return Settings(**overrides)  # type: ignore[arg-type]
    except ValidationError as exc:
        problems = []
        for e in exc.errors():
            name = "_".join(str(part) for part in e["loc"])
            # a token or a URL with a password is never echoed back
            shown = "" if name in _SECRET or "input" not in e else f"={e['input']!r}"
            problems.append(f"PHIRL_{name.upper()}{shown}: {e['msg'].removeprefix('Value error, ')}")
        raise SettingsError("invalid service settings: " + "; ".join(problems)) from None


@lru_cache
def get_settings() -> Settings:
    """The process's settings (read once); :class:`SettingsError` naming each bad variable."""
    return load_settings()
