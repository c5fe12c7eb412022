"""Every command the README shows is one the code accepts (issue 19: a new user runs them as written).

Each ```bash block of README.md is read as a new user would paste it (continuation lines joined,
comments dropped). Every ``phirl`` command is parsed by the CLI itself (its subcommands, options
and their types: a renamed option or a removed command fails here); every ``curl`` line names a
route the service has, with that method, and its JSON body is one the route's request model
accepts. Lines with a placeholder (``...``) and commands of other programs (make, docker, export)
are not checked. Running the blocks end to end (training runs of 200k to 1.28M steps, a robomimic
file, Docker) is beyond a test's time; tests/backend and tests/worker run each feature itself.
"""

from __future__ import annotations

import json
import re
import shlex
from pathlib import Path
from typing import Any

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
