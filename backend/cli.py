"""The ``phirl`` command: the core library's commands plus the service's (``db``, ``api``).

The console script points here so that ``phirl/`` itself never imports the web stack; service
modules are imported inside the commands.
"""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Any

import typer
from tqdm import tqdm

from backend.cli_accounts import accounts_app
from phirl.cli import IMPORT_HOOKS, app, console


def _register_in_database(result: Any, data_dir: Path) -> str | None:
    """After ``phirl demos import``: make the registered file a dataset of the service too."""
    from sqlalchemy import inspect

    from backend.core.config import load_settings
    from backend.db.session import make_engine, make_session_factory, session_scope
    from backend.services.datasets import DatasetExistsError, add_dataset_rows

    settings = load_settings(data_dir=data_dir)
    engine = make_engine(settings.resolved_database_url, settings.sqlite_synchronous)
    try:
        if "datasets" not in inspect(engine).get_table_names():
            return "(no service database here yet: `phirl db upgrade`, then import again to add it)"
        with session_scope(make_session_factory(engine)) as session:
            dataset = add_dataset_rows(session, result.path, result.name, result.summary)
            return f"added to the service database as dataset {dataset.id} ({dataset.num_demos} demos)"
    except DatasetExistsError:
        return f"the service database already has a dataset named {result.name!r}"
    finally:
        engine.dispose()


IMPORT_HOOKS.append(_register_in_database)

app.add_typer(accounts_app, name="accounts")

db_app = typer.Typer(help="The service's database (Alembic migrations).", no_args_is_help=True)
app.add_typer(db_app, name="db")


@db_app.command("upgrade")
def db_upgrade(revision: Annotated[str, typer.Argument(help="Target revision.")] = "head") -> None:
    """Migrate the database (PHIRL_DATABASE_URL, default a SQLite file in PHIRL_DATA_DIR) to head."""
    from backend.core.config import get_settings
    from backend.db.migrate import upgrade

    url = get_settings().resolved_database_url
    upgrade(url, revision)
    console.print(f"database at {url.split('@')[-1]} is at {revision}")


@db_app.command("downgrade")
def db_downgrade(revision: Annotated[str, typer.Argument(help="Target revision.")] = "base") -> None:
    """Migrate the database down (default: to empty)."""
    from backend.core.config import get_settings
    from backend.db.migrate import downgrade

    url = get_settings().resolved_database_url
    downgrade(url, revision)
    console.print(f"database at {url.split('@')[-1]} is at {revision}")


@app.command("seed")
def seed(
    demos: Annotated[int, typer.Option(help="Fast-task demos in the demo dataset.")] = 30,
    url: Annotated[
        str | None,
        typer.Option(help="Where the app will be served, for the printed link (default: PHIRL_PUBLIC_URL)."),
    ] = None,
    simulated_labels: Annotated[
        bool,
        typer.Option(
            help="Also label the campaign's segments with a simulated annotator (source simulated), "
            "so a training job can run before anyone has labelled."
        ),
    ] = False,
) -> None:
    """Seed a small demo dataset with clips, a campaign and an annotator (idempotent).

    Creates the first admin if none exists. The annotator's sign-in link is printed once.
    """
    from sqlalchemy import select

    from backend.cli_accounts import public_url, sign_in_link
    from backend.core.config import get_settings
    from backend.db.models import Annotator, Campaign, Dataset, Mode, Role
    from backend.db.session import make_engine, make_session_factory, session_scope
    from backend.services.accounts import bootstrap_admin, create_annotator
    from backend.services.active import place_demos
    from backend.services.campaigns import choose_demos
    from backend.services.clips import link_clips
    from backend.services.datasets import register_dataset
    from backend.services.labels import SIMULATED_ACCOUNT, add_simulated_labels
    from phirl.common.vec_env import available_cores
    from phirl.demos.generate import generate_fastlift
    from phirl.demos.hdf5 import write_dataset
    from phirl.render.clips import RenderSpec, render_dataset

    settings = get_settings()
    factory = make_session_factory(make_engine(settings.resolved_database_url, settings.sqlite_synchronous))
    with session_scope(factory) as session:
        made = bootstrap_admin(session, settings.admin_token)
        if made is not None and not settings.admin_token:
            console.print(
                f"created the first admin; its token (shown once): [bold]{made[1]}[/bold]", soft_wrap=True
            )
        admin = session.scalar(select(Annotator).where(Annotator.role == Role.admin).order_by(Annotator.id))
        assert admin is not None
        if session.scalar(select(Dataset).where(Dataset.name == "demo-fastlift-mh")) is None:
            source = settings.data_dir / "seed" / "demo-fastlift-mh.hdf5"
            write_dataset(source, generate_fastlift("mh", demos, seed=0, full_horizon=True))
            dataset = register_dataset(session, source, settings.data_dir, name="demo-fastlift-mh")
            clips = settings.data_dir / "clips" / dataset.name
            with tqdm(total=demos, unit="demo", desc="rendering clips") as bar:
                render_dataset(
                    dataset.path,
                    clips,
                    RenderSpec(),
                    workers=min(4, available_cores(), max(1, demos // 4)),
                    on_demo=lambda _n: bar.update(1),
                )
            link_clips(session, dataset, clips)
            annotator, token = create_annotator(session, "demo-annotator", Role.annotator)
            campaign = Campaign(
                name="demo: progress, 20% of demos",
                dataset_id=dataset.id,
                mode=Mode.progress,
                fraction=0.2,
                seed=0,
                k=1,
                blind=True,
                created_by=admin.id,
            )
            campaign.members = [annotator]
            session.add(campaign)
            session.flush()
            place_demos(session, campaign, choose_demos(list(dataset.demos), 0.2, 0), "random")
            console.print(
                f"seeded dataset 'demo-fastlift-mh' ({demos} demos, clips), progress campaign {campaign.id}"
            )
            console.print(
                "annotate in the browser (link shown once): "
                f"[bold]{sign_in_link(public_url(url), 'annotator', token)}[/bold]",
                soft_wrap=True,
            )
        else:
            console.print("demo dataset already seeded")
        if simulated_labels:
            campaign = session.scalar(
                select(Campaign)
                .join(Dataset, Dataset.id == Campaign.dataset_id)
                .where(Dataset.name == "demo-fastlift-mh", Campaign.mode == Mode.progress)
                .order_by(Campaign.id)
            )
            if campaign is None:
                raise typer.BadParameter("the demo dataset has no progress campaign to label")
            added = add_simulated_labels(session, campaign, admin)
            console.print(
                f"campaign {campaign.id}: {added} simulated labels added (account {SIMULATED_ACCOUNT!r}, "
                "source simulated)"
            )


@app.command("worker")
def worker_cmd(
    concurrency: Annotated[int, typer.Option(help="Jobs at a time (worker processes).")] = 1,
) -> None:
    """Run a Celery worker for the jobs (same settings as the API: PHIRL_DATABASE_URL, PHIRL_BROKER_URL)."""
    import os

    from phirl.common.vec_env import available_cores

    # Each job's env processes get an equal share of the cores (the job processes inherit this).
    if not int(os.environ.get("PHIRL_WORKER_CORES", "0") or 0):
        os.environ["PHIRL_WORKER_CORES"] = str(max(1, available_cores() // max(1, concurrency)))
    from backend.core.config import get_settings
    from backend.core.supervisor import exit_with_parent
    from worker.tasks import app as celery_app

    exit_with_parent()  # under `phirl up`: no orphan worker if it is killed
    if get_settings().worker_nice:
        os.nice(get_settings().worker_nice)  # jobs yield the cores to the API (PHIRL_WORKER_NICE)

    pool = "solo" if concurrency == 1 else "prefork"
    celery_app.worker_main(
        [
            "worker",
            f"--pool={pool}",
            f"--concurrency={concurrency}",
            "--loglevel=INFO",
            "--without-gossip",
            "--without-mingle",
        ]
    )


@app.command("up")
def up(
    host: Annotated[str, typer.Option(help="Interface to bind.")] = "127.0.0.1",
    port: Annotated[int, typer.Option(help="Port.")] = 8000,
) -> None:
    """The API and one embedded worker in one command (what `make up` runs); Ctrl-C stops both.

    The worker is started again if it dies (restarts are printed), dies with this command even when
    this one is killed, and a reaper here takes back the jobs of a worker that died mid-job.
    """
    import sys
    import threading

    from backend.core.config import get_settings
    from backend.core.supervisor import Supervisor
    from backend.services.jobs import reaper_loop

    worker = Supervisor([sys.executable, "-m", "backend.cli", "worker"], on_event=console.print)
    stop_reaper = threading.Event()
    reaper = threading.Thread(
        target=reaper_loop, args=(get_settings(), stop_reaper), name="phirl-reaper", daemon=True
    )
    worker.start()
    reaper.start()
    try:
        api(host=host, port=port, workers=1, access_log=True)
    finally:
        stop_reaper.set()
        worker.close(timeout=30)


@app.command("api")
def api(
    host: Annotated[str, typer.Option(help="Interface to bind.")] = "127.0.0.1",
    port: Annotated[int, typer.Option(help="Port.")] = 8000,
    workers: Annotated[int, typer.Option(help="uvicorn worker processes.")] = 1,
    access_log: Annotated[
        bool, typer.Option(help="Log every request (about a tenth of a label submit's CPU).")
    ] = True,
) -> None:
    """Serve the REST API alone (migrate first with `phirl db upgrade`); docs at /docs."""
    import uvicorn

    from backend.core.config import get_settings
    from backend.db.session import make_engine, make_session_factory, session_scope
    from backend.services.accounts import bootstrap_admin

    settings = get_settings()
    with session_scope(
        make_session_factory(make_engine(settings.resolved_database_url, settings.sqlite_synchronous))
    ) as session:
        made = bootstrap_admin(session, settings.admin_token)
    if made is not None and not settings.admin_token:
        console.print(
            f"created the first admin; its token (shown once): [bold]{made[1]}[/bold]", soft_wrap=True
        )
    console.print(
        f"phirl on http://{host}:{port}/ (annotate), http://{host}:{port}/dashboard.html (researchers), "
        f"API http://{host}:{port}/api (docs: /docs)"
    )
    uvicorn.run(
        "backend.main:create_app",
        factory=True,
        host=host,
        port=port,
        workers=workers,
        log_level="info",
        access_log=access_log,
    )


def main() -> None:
    """The console script: ``app``, with a bad ``PHIRL_*`` setting said in one line (exit 2)."""
    from backend.core.config import SettingsError

    try:
        app()
    except SettingsError as exc:
        console.print(f"[red]error:[/red] {exc}", soft_wrap=True, highlight=False)
        raise SystemExit(2) from None


if __name__ == "__main__":
    main()
