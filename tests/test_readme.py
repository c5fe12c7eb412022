"""Every command the README shows is one the code accepts (issue 19: a new user runs them as written).

Each ```bash block of README.md is read as a new user would paste it (continuation lines joined,
comments dropped). Every ``phirl`` command is parsed by the CLI itself (its subcommands, options
and their types: a renamed option or a removed command fails here); every ``curl`` line names a
route the service has, with that method, and its JSON body is one the route's request model
accepts. Lines with a placeholder (``...``) and commands of other programs (make, docker, export)
are not checked here.

Then the whole README is run, in order, in a fresh folder (``test_the_readme_runs_end_to_end...``):
``make up`` serving, every ``phirl`` and ``curl`` line through bash as pasted, budgets and sizes
scaled down (``SCALE``), and the few lines that cannot run here listed with why (``NOT_HERE``).
"""

from __future__ import annotations

import json
import os
import re
import shlex
import shutil
import signal
import socket
import subprocess
import threading
import time
from pathlib import Path
from typing import Any

import httpx
import pytest
import typer
from pydantic import BaseModel, ValidationError

from backend.cli import app as cli_app
from backend.core.config import Settings
from backend.main import create_app

README = Path(__file__).resolve().parents[1] / "README.md"


def _commands() -> list[tuple[int, str]]:
    """(line number, command) for every command line of the README's bash blocks."""
    out: list[tuple[int, str]] = []
    inside, pending, start = False, "", 0
    for number, line in enumerate(README.read_text().splitlines(), start=1):
        if line.startswith("```"):
            inside = line.strip() == "```bash"
            continue
        if not inside:
            continue
        code = line.split(" #", 1)[0].rstrip() if not line.lstrip().startswith("#") else ""
        if not code.strip() and not pending:
            continue
        if not pending:
            start = number
        if code.endswith("\\"):
            pending += code[:-1] + " "
            continue
        pending += code
        # a JSON body spread over several lines: keep reading until its quote closes
        if pending.count("'") % 2:
            pending += "\n"
            continue
        out.append((start, pending.strip()))
        pending = ""
    return out


COMMANDS = _commands()


def test_the_readme_has_the_commands_this_test_checks() -> None:
    kinds = [shlex.split(c)[0].rsplit("/", 1)[-1] for _, c in COMMANDS]
    assert kinds.count("phirl") >= 25 and kinds.count("curl") >= 13, kinds


def _parse_cli(args: list[str]) -> None:
    """Parse ``phirl ARGS`` as the CLI would, down to the leaf command, without running it.

    (typer ships its own copy of click, so the classes are typer's: groups are told by
    ``resolve_command``; a usage error raises typer's ``UsageError``, which has ``format_message``.)
    """
    command = typer.main.get_command(cli_app)
    context = command.make_context("phirl", list(args))
    while hasattr(command, "resolve_command"):
        rest = [*getattr(context, "_protected_args", []), *context.args]
        name, sub, rest = command.resolve_command(context, rest)
        assert sub is not None, f"no command {name!r}"
        command = sub
        context = sub.make_context(name, rest, parent=context)


@pytest.mark.parametrize(
    ("line", "command"), [(n, c) for n, c in COMMANDS if shlex.split(c)[0].endswith("phirl")]
)
def test_every_phirl_command_in_the_readme_parses(line: int, command: str) -> None:
    if "..." in command:
        pytest.skip("a placeholder (phirl train ... --resume)")
    try:
        _parse_cli(shlex.split(command)[1:])
    except Exception as exc:  # typer's UsageError and its kin
        message = exc.format_message() if hasattr(exc, "format_message") else repr(exc)
        pytest.fail(f"README line {line}: {command}\n{message}")


@pytest.fixture(scope="module")
def openapi(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Any]:
    """The service's OpenAPI document (its routes, methods and request models)."""
    data = tmp_path_factory.mktemp("readme")
    settings = Settings(data_dir=data, database_url=f"sqlite:///{data / 'phirl.db'}")
    return create_app(settings).openapi()


def _models() -> dict[str, type[BaseModel]]:
    """The service's pydantic models by name (OpenAPI's component names are the class names)."""
    found: dict[str, type[BaseModel]] = {}
    todo = list(BaseModel.__subclasses__())
    while todo:
        cls = todo.pop()
        todo += cls.__subclasses__()
        if cls.__module__.startswith("backend."):
            found[cls.__name__] = cls
    return found


def _curl(command: str) -> tuple[str, str, Any]:
    """Method, path and JSON body (or None) of a curl command line."""
    words = shlex.split(command)[1:]
    method, body, url = "GET", None, None
    i = 0
    while i < len(words):
        word = words[i]
        if word == "-X":
            method, i = words[i + 1], i + 2
            continue
        if word in ("-H", "-d"):
            if word == "-d":
                body = json.loads(words[i + 1])
                method = "POST" if method == "GET" else method
            i += 2
            continue
        if not word.startswith("-"):
            url = word
        i += 1
    assert url is not None, command
    path = "/" + url.split("/", 1)[1] if "/" in url else "/"
    return method, path.split("?", 1)[0], body


@pytest.mark.parametrize(("line", "command"), [(n, c) for n, c in COMMANDS if c.startswith("curl")])
def test_every_curl_line_in_the_readme_names_a_route_and_a_body_it_takes(
    line: int, command: str, openapi: dict[str, Any]
) -> None:
    method, path, body = _curl(command)
    templates = [t for t in openapi["paths"] if re.fullmatch(re.sub(r"\{[^}]+\}", "[^/]+", t), path)]
    assert templates, f"README line {line}: the service has no route {path}"
    operations = {m.upper(): op for t in templates for m, op in openapi["paths"][t].items()}
    assert method in operations, f"README line {line}: {path} takes {sorted(operations)}, not {method}"
    if body is None:
        return
    content = operations[method].get("requestBody", {}).get("content", {})
    assert "application/json" in content, f"README line {line}: {method} {path} takes no JSON body"
    schema = content["application/json"]["schema"]
    if "discriminator" in schema:  # a union of bodies told apart by one field (POST /api/jobs: kind)
        tag = schema["discriminator"]["propertyName"]
        assert tag in body, f"README line {line}: the body has no {tag!r}"
        ref = schema["discriminator"]["mapping"][body[tag]]
    else:
        ref = schema["$ref"]
    name = ref.rsplit("/", 1)[-1]
    model = _models()[name]
    try:
        model.model_validate(body)
    except ValidationError as exc:
        pytest.fail(f"README line {line}: {method} {path} refuses the README's body ({name}):\n{exc}")


# -- The README run end to end, as a new user runs it ---------------------------------------------
#
# Every command of every bash block, in order, in a fresh folder: `make up` serving in the
# background (its printed admin token is what `export TOKEN=...` stands for), every `phirl` and
# `curl` line run by bash as pasted. Only budgets and sizes are scaled (the table below), the port
# is a free one, and a line waits for the job it reads to end (a person types the next line after
# a 2,048-step job has ended). What cannot run here is listed with its reason.

#: (pattern, replacement): budgets and sizes only, so each command does what the README says, smaller.
SCALE: list[tuple[str, str]] = [
    (r"--num \d+", "--num 3"),
    (r"--steps \d+", "--steps 2048"),
    # fast-task runs long enough for an in-training evaluation (the best policy), robosuite's short
    (r"--task fastlift (.*)--steps \d+", r"--task fastlift \1--steps 20480"),
    (r"phirl demos expert (.*)$", r"phirl demos expert \1 --steps 2048"),
    (r'"steps": \d+', '"steps": 2048'),
    (r'"total_steps": \d+', '"total_steps": 2048'),
    (r'"trials": \d+', '"trials": 2'),
    (r'"seeds": \[[^\]]*\]', '"seeds": [0]'),
    (r'"annotated_fractions": \[[^\]]*\]', '"annotated_fractions": [0.2]'),
    (r'"eval_episodes_during": \d+', '"eval_episodes_during": 2'),
    (r"--pairs \d+", "--pairs 20"),
    (r"--bc-epochs \d+", "--bc-epochs 1"),
    (r"--size \d+", "--size 64"),
    # the robomimic download (no internet here): the robosuite demos of the line above, same format
    (r"~/robomimic/lift/mh/low_dim_v15\.hdf5", "data/lift_mh.hdf5"),
]
#: The same for the example specs the README runs (examples/*.yaml, in the fresh folder's copy).
SPEC_SCALE: list[tuple[str, str]] = [
    (r"total_steps: \d+", "total_steps: 4096"),
    (r"trials: \d+", "trials: 2"),
    (r"eval_every: \d+", "eval_every: 1"),
]
#: Lines that do not run here, and why (matched against the start of the command).
NOT_HERE: dict[str, str] = {
    "make test": "this suite itself",
    "export PHIRL_ADMIN_TOKEN": "the Docker set-up's first step (no Docker here)",
    "docker compose": "no Docker here",
    "phirl tune examples/lr.yaml --storage": "host/db: one's own Postgres (see tests/phirl/test_tune.py)",
}
REPO = README.parent


def _scaled(command: str, port: int) -> str:
    for pattern, replacement in SCALE:
        command = re.sub(pattern, replacement, command)
    return command.replace("localhost:8000", f"localhost:{port}")


def _run_readme(workdir: Path, port: int, log: list[str]) -> None:
    """Run the README's commands in ``workdir`` (a fresh folder laid out like a clone)."""
    env = {**os.environ, "PHIRL_DATA_DIR": str(workdir / "data"), "MUJOCO_GL": "egl"}
    env.pop("PHIRL_DATABASE_URL", None)
    env.pop("PHIRL_ADMIN_TOKEN", None)
    server: subprocess.Popen[str] | None = None
    last_train = ""
    not_here = dict(NOT_HERE)
    if not (workdir.parent / "shared").is_dir():
        not_here["phirl labels check ../shared"] = "shared/ is not beside this clone"
    try:
        for line, command in COMMANDS:
            skip = next((why for start, why in not_here.items() if command.startswith(start)), None)
            if skip:
                log.append(f"line {line}: not run ({skip}): {command}")
                continue
            if command == "make up":
                server, env["TOKEN"] = _make_up(workdir, port, env)
                log.append(f"line {line}: make up: serving on {port}")
                continue
            if command.startswith("export TOKEN="):
                continue  # the token `make up` printed is in TOKEN already
            if command == "source .venv/bin/activate":  # what it does, for the lines after it
                env["VIRTUAL_ENV"] = str(workdir / ".venv")
                env["PATH"] = f"{workdir / '.venv' / 'bin'}:{env['PATH']}"
                continue
            if "..." in command:  # `phirl train ... --resume`: the train line above, and these options
                command = command.replace("phirl train ...", last_train, 1)
            if command.startswith("phirl train "):
                last_train = command.split(" --resume")[0].split(" --bc-epochs")[0]
            if command.startswith("curl"):
                _wait_for_what_it_reads(command, port, env["TOKEN"])
            scaled = _scaled(command, port)
            if scaled.startswith("curl"):  # curl is 0 on a 4xx without -f: check the status too
                scaled = scaled.replace("curl ", "curl -sS -o /dev/stderr -w '%{http_code}' ", 1)
                if " -fO " in scaled:
                    scaled = scaled.replace(" -o /dev/stderr", "", 1)
            started = time.monotonic()
            code, stdout, stderr = _bash(scaled, workdir, env)
            took = time.monotonic() - started
            out = (stdout + stderr)[-3000:]
            log.append(f"line {line}: {took:.1f} s, exit {code}: {scaled}")
            assert code == 0, f"README line {line} failed: {scaled}\n{out}"
            if scaled.startswith("curl"):
                status = int(stdout[-3:])
                assert status < 400, f"README line {line}: HTTP {status}: {scaled}\n{out}"
            if " --resume" in command:  # exit 0 alone would not tell a resume from a fresh start
                assert "resuming from" in stdout, f"README line {line} did not resume:\n{out}"
    finally:
        if server is not None:
            _stop(server)


def _bash(command: str, cwd: Path, env: dict[str, str], timeout_s: float = 600) -> tuple[int, str, str]:
    """Run ``command`` in bash in a process group of its own (killed whole if it overruns)."""
    proc = subprocess.Popen(
        ["bash", "-c", command],
        cwd=cwd,
        env=env,
        text=True,
        start_new_session=True,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
    )
    try:
        stdout, stderr = proc.communicate(timeout=timeout_s)
    except subprocess.TimeoutExpired:
        _stop(proc)
        pytest.fail(f"over {timeout_s:.0f} s: {command}")
    return proc.returncode, stdout, stderr


def _stop(proc: subprocess.Popen[str]) -> None:
    """SIGTERM to the process's whole group (make's shell does not pass it on), then SIGKILL."""
    for sig, wait_s in ((signal.SIGTERM, 60), (signal.SIGKILL, 10)):
        try:
            os.killpg(proc.pid, sig)
        except ProcessLookupError:
            return
        try:
            proc.wait(timeout=wait_s)
        except subprocess.TimeoutExpired:
            continue
        # the group may outlive its leader (phirl up's worker): look once more
        try:
            os.killpg(proc.pid, 0)
        except ProcessLookupError:
            return


def _make_up(workdir: Path, port: int, env: dict[str, str]) -> tuple[subprocess.Popen[str], str]:
    """`make up` in the background until it serves; the admin token it printed."""
    # In the clone itself (its stamp says whether to reinstall: never into a folder of copies).
    server = subprocess.Popen(
        ["make", "-C", str(REPO), "up", f"PORT={port}", f"DATA_DIR={workdir / 'data'}"],
        cwd=workdir,
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
        start_new_session=True,
    )
    printed: list[str] = []
    threading.Thread(target=lambda: printed.extend(iter(server.stdout.readline, "")), daemon=True).start()
    deadline = time.monotonic() + 600
    while time.monotonic() < deadline:
        assert server.poll() is None, "make up ended:\n" + "".join(printed)[-3000:]
        try:
            if httpx.get(f"http://127.0.0.1:{port}/api/health", timeout=1).status_code == 200:
                break
        except httpx.HTTPError:
            pass
        time.sleep(0.5)
    else:
        pytest.fail("make up did not serve in 600 s:\n" + "".join(printed)[-3000:])
    found = re.search(r"its token \(shown once\): (phirl_\S+)", "".join(printed))
    assert found, "make up printed no admin token:\n" + "".join(printed)[-3000:]
    return server, found.group(1)


def _wait_for_what_it_reads(command: str, port: int, token: str, timeout_s: float = 600) -> None:
    """Before a line that reads a job's or an experiment's result: wait for it to end."""
    found = re.search(r"/api/(jobs|tunes|experiments)/(\d+)/(artifacts|report)", command)
    if found is None:
        return
    kind, number = found.group(1), found.group(2)
    url = f"http://127.0.0.1:{port}/api/{'jobs' if kind == 'tunes' else kind}/{number}"
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        body = httpx.get(url, headers={"Authorization": f"Bearer {token}"}, timeout=10).json()
        counts = body.get("counts") or {}  # an experiment: its runs per status
        running = body.get("status") in ("queued", "running") or any(
            counts.get(s) for s in ("queued", "running")
        )
        if not running:
            return
        time.sleep(1)
    pytest.fail(f"{url} did not end in {timeout_s:.0f} s")


@pytest.mark.slow
def test_the_readme_runs_end_to_end_on_a_fresh_data_dir(tmp_path: Path) -> None:
    if shutil.which("curl") is None or not (REPO / ".venv" / "bin" / "phirl").exists():
        pytest.skip("needs curl and the README's .venv (make install)")
    # `make up` would reinstall into the venv first (its stamp is older than pyproject.toml)
    if subprocess.run(["make", "-C", str(REPO), "-q", "install"], capture_output=True).returncode != 0:
        pytest.skip("the venv is older than pyproject.toml: run `make install` first")
    # A fresh folder for the commands' relative paths (data/, runs/), with the clone's venv and
    # shared/ beside it as in a clone; `make up` runs in the clone with DATA_DIR here.
    workdir = tmp_path / "phirl"
    workdir.mkdir()
    (workdir / ".venv").symlink_to(REPO / ".venv")
    shutil.copytree(REPO / "examples", workdir / "examples")
    for spec in (workdir / "examples").glob("*.yaml"):  # their budgets, scaled like the commands'
        text = spec.read_text()
        for pattern, replacement in SPEC_SCALE:
            text = re.sub(pattern, replacement, text)
        spec.write_text(text)
    if (REPO.parent / "shared").is_dir():
        (tmp_path / "shared").symlink_to(REPO.parent / "shared")
    log: list[str] = []
    try:
        _run_readme(workdir, _free_port(), log)
    finally:
        print("\n".join(log))
    ran = [entry for entry in log if "exit 0" in entry]
    assert len(ran) >= 30, log  # every line but those NOT_HERE lists


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])
