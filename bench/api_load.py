"""Load on the label endpoint: concurrent clients posting progress labels against a real uvicorn.

    python bench/api_load.py [--clients 32] [--seconds 30] [--database sqlite|postgres] [--workers 1]
                             [--attacker] [--import-demos N] [--rate R]

Starts ``phirl api`` (uvicorn) on a fresh, migrated database with one dataset (400 fast-task
demos, 4,000 segments) and a campaign in which every client is a member and ``k`` equals the
number of clients, so no client runs out of segments. Each client loops: ``POST
/api/labels/progress`` with an ``Idempotency-Key``, one request at a time. Reports throughput,
p50 / p99 latency, and acknowledged (201) labels against the rows stored. Writes
``bench/out/api_load_<database>[_attacker][_import].json``.

``--attacker``: one more task sends, as fast as it is answered, bodies over the limits (2 MiB with
and without a token), an Idempotency-Key of 300 characters and a made-up token; the honest
clients' numbers are reported apart, and the attacker's status codes counted.
``--import-demos N``: a worker process runs, and a server-path dataset of ``N`` demos (over
``PHIRL_IMPORT_INLINE_MB``: a background import job) is registered as the load starts, and the
load runs until the import ends (``--seconds`` caps it); latencies are also reported per phase of
the import ("checking" the file, writing "rows"), with the import's own time.
``--rate R``: instead of each client sending as soon as it is answered (which measures how much
the server takes: latency is then the queue of 32 clients), the clients send ``R`` labels per
second in all at fixed times, and latency counts from each label's planned time: what an
annotator waits at a given load. ``--warmup S``: labels of the first ``S`` seconds (32 connections
opening, the server's first statements) form their own "warmup" phase, outside the totals.
``server_cpu_ms_per_label``: the API processes' CPU time (``/proc``, Linux) over the load, per
acknowledged label; at a fixed ``--rate`` the steadiest way to compare two versions of the server.
"""

from __future__ import annotations

import argparse
import asyncio
import concurrent.futures
import json
import multiprocessing
import os
import socket
import subprocess
import sys
import tempfile
import time
import uuid
from pathlib import Path

import httpx
import numpy as np

OUT = Path(__file__).resolve().parent / "out"
#: What the server is doing besides the load: "load" alone, or an import's "checking" / "rows".
PHASE = ["load"]
#: Labels planned (or sent) before this time are tagged "warmup" and left out of the totals.
WARM_UNTIL = [0.0]
ADMIN = "phirl_bench-admin"
POSTGRES = os.environ.get("PHIRL_TEST_POSTGRES", "postgresql+psycopg://postgres@127.0.0.1:5432/test")


def cpu_seconds(pid: int) -> float:
    """User + system CPU seconds of ``pid`` and its live children (Linux ``/proc``; uvicorn's workers).

    At a fixed ``--rate`` this, per label, is the server's cost of one label: much steadier than
    saturated throughput on a machine whose speed drifts, so two versions compare in a few runs.
    """
    tick = os.sysconf("SC_CLK_TCK")

    def stat(p: int) -> list[str]:
        # the command name (field 2) may hold spaces: split after its closing parenthesis
        return Path(f"/proc/{p}/stat").read_text().rpartition(")")[2].split()

    pids = [pid]
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit():
            try:
                if int(stat(int(entry.name))[1]) == pid:
                    pids.append(int(entry.name))
            except (OSError, IndexError, ValueError):
                continue
    total = 0
    for p in pids:
        try:
            fields = stat(p)
        except OSError:
            continue
        total += int(fields[11]) + int(fields[12])  # utime, stime (fields 14 and 15 of stat)
    return total / tick


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def database(kind: str, root: Path) -> tuple[str, str | None]:
    """A fresh database URL (and the Postgres schema to drop afterwards)."""
    if kind == "sqlite":
        return f"sqlite:///{root / 'phirl.db'}", None
    from sqlalchemy import create_engine, text

    schema = f"bench_{uuid.uuid4().hex[:10]}"
    engine = create_engine(POSTGRES)
    with engine.begin() as conn:
        conn.execute(text(f'CREATE SCHEMA "{schema}"'))
    engine.dispose()
    return f"{POSTGRES}?options=-csearch_path%3D{schema}", schema


def drop_schema(schema: str | None) -> None:
    if schema is None:
        return
    from sqlalchemy import create_engine, text

    engine = create_engine(POSTGRES)
    with engine.begin() as conn:
        conn.execute(text(f'DROP SCHEMA "{schema}" CASCADE'))
    engine.dispose()


def seed(base: str, demos_path: Path, clients: int) -> tuple[int, list[str], list[int]]:
    """Dataset, campaign, client accounts; returns the campaign id, client tokens, segment ids."""
    admin = {"Authorization": f"Bearer {ADMIN}"}
    with httpx.Client(base_url=base, headers=admin, timeout=120) as c:
        ds = c.post("/api/datasets", json={"path": str(demos_path), "name": "load"}).raise_for_status().json()
        tokens, ids = [], []
        for i in range(clients):
            r = c.post("/api/annotators", json={"name": f"client{i}", "role": "annotator"}).raise_for_status()
            tokens.append(r.json()["token"])
            ids.append(r.json()["id"])
        body = {"name": "load", "dataset_id": ds["id"], "fraction": 1.0, "k": clients, "members": ids}
        camp = c.post("/api/campaigns", json=body).raise_for_status().json()
        segments = []
        for demo in c.get(f"/api/datasets/{ds['id']}/demos").raise_for_status().json():
            segments += [s["id"] for s in c.get(f"/api/demos/{demo['id']}/segments").json()]
    return int(camp["id"]), tokens, segments


class RawClient:
    """A minimal HTTP/1.1 keep-alive client on asyncio streams (JSON POSTs only).

    httpx spends about as much CPU per request as the server does; on a two-core machine that
    caps what the benchmark can see, so the measuring loop uses this instead.
    """

    def __init__(self, host: str, port: int, token: str) -> None:
        self.host, self.port, self.token = host, port, token
        self.reader: asyncio.StreamReader | None = None
        self.writer: asyncio.StreamWriter | None = None

    async def post(self, path: str, body: bytes, headers: dict[str, str]) -> tuple[int, bytes]:
        if self.writer is None:
            self.reader, self.writer = await asyncio.open_connection(self.host, self.port)
        extra = "".join(f"{k}: {v}\r\n" for k, v in headers.items())
        head = (
            f"POST {path} HTTP/1.1\r\nHost: {self.host}\r\nAuthorization: Bearer {self.token}\r\n"
            f"Content-Type: application/json\r\nContent-Length: {len(body)}\r\n{extra}\r\n"
        )
        self.writer.write(head.encode())
        self.writer.write(body)
        assert self.reader is not None
        status_line = await self.reader.readline()
        status_code = int(status_line.split()[1])
        length = 0
        while (line := await self.reader.readline()) not in (b"\r\n", b""):
            name, _, value = line.partition(b":")
            if name.strip().lower() == b"content-length":
                length = int(value)
        return status_code, await self.reader.readexactly(length)

    async def close(self) -> None:
        if self.writer is not None:
            self.writer.close()


async def raw_client_loop(
    base: str,
    token: str,
    campaign: int,
    segments: list[int],
    until: list[float],
    lat: list[tuple[float, str]],
    acked: list[int],
    schedule: tuple[float, float] | None = None,
) -> int:
    """One client's labels, each sent once the last is answered, or, with ``schedule`` = (first
    send time, interval), at fixed times: an open loop whose latency counts from the planned send
    time, so a client held up behind a slow answer is charged for it (no coordinated omission)."""
    host, port = base.removeprefix("http://").split(":")
    client = RawClient(host, int(port), token)
    errors = 0
    try:
        for n, seg in enumerate(segments):
            if schedule is not None:
                planned = schedule[0] + n * schedule[1]
                if planned >= until[0]:
                    break
                await asyncio.sleep(max(0.0, planned - time.perf_counter()))
            if time.perf_counter() >= until[0]:
                break
            body = json.dumps({"segment_id": seg, "campaign_id": campaign, "value": float(seg % 101)})
            t0 = time.perf_counter() if schedule is None else planned
            code, payload = await client.post(
                "/api/labels/progress", body.encode(), {"Idempotency-Key": f"{token[-8:]}-{seg}"}
            )
            lat.append((time.perf_counter() - t0, "warmup" if t0 < WARM_UNTIL[0] else PHASE[0]))
            if code == 201:
                acked.append(json.loads(payload)["id"])
            else:
                errors += 1
    finally:
        await client.close()
    return errors


async def httpx_client_loop(
    base: str,
    token: str,
    campaign: int,
    segments: list[int],
    until: list[float],
    lat: list[tuple[float, str]],
    acked: list[int],
) -> int:
    errors = 0
    async with httpx.AsyncClient(
        base_url=base, headers={"Authorization": f"Bearer {token}"}, timeout=30
    ) as c:
        for seg in segments:
            if time.perf_counter() >= until[0]:
                break
            t0 = time.perf_counter()
            r = await c.post(
                "/api/labels/progress",
                json={"segment_id": seg, "campaign_id": campaign, "value": float(seg % 101)},
                headers={"Idempotency-Key": f"{token[-8:]}-{seg}"},
            )
            lat.append((time.perf_counter() - t0, "warmup" if t0 < WARM_UNTIL[0] else PHASE[0]))
            if r.status_code == 201:
                acked.append(r.json()["id"])
            else:
                errors += 1
    return errors


async def attacker_loop(base: str, token: str, campaign: int, segment: int, until: float) -> dict[str, int]:
    """Bad requests, one at a time, until ``until``: returns how often each status code came."""
    host, port = base.removeprefix("http://").split(":")
    big = b"[" + b"0," * (1 << 20) + b"0]"  # 2 MiB
    label = json.dumps({"segment_id": segment, "campaign_id": campaign, "value": 1.0}).encode()
    attacks = [
        (RawClient(host, int(port), "phirl_not-a-token-at-all"), big, {}),
        (RawClient(host, int(port), token), big, {}),
        (RawClient(host, int(port), token), label, {"Idempotency-Key": "k" * 300}),
        (RawClient(host, int(port), "phirl_not-a-token-at-all"), label, {}),
    ]
    codes: dict[str, int] = {}
    i = 0
    while time.perf_counter() < until:
        client, body, headers = attacks[i % len(attacks)]
        i += 1
        try:
            code, _ = await client.post("/api/labels/progress", body, headers)
        except (ConnectionError, asyncio.IncompleteReadError, ValueError, IndexError):
            code = 0  # the server closed the connection after refusing a body: reconnect
            await client.close()
            client.writer = None
        codes[str(code)] = codes.get(str(code), 0) + 1
    for client, _, _ in attacks:
        await client.close()
    return codes


def run_attacker(base: str, token: str, campaign: int, segment: int, seconds: float) -> dict[str, int]:
    """:func:`attacker_loop` for ``seconds``, in a process of its own."""
    return asyncio.run(attacker_loop(base, token, campaign, segment, time.perf_counter() + seconds))


def many_demos_file(path: Path, demos: int) -> None:
    """A dataset of ``demos`` copies of one fast-task demo (h5py copies: seconds, not minutes)."""
    import h5py

    from phirl.demos.generate import generate_fastlift
    from phirl.demos.hdf5 import write_dataset

    write_dataset(path, generate_fastlift("mh", 1, seed=1))
    with h5py.File(path, "r+") as f:
        data = f["data"]
        first = next(iter(data))
        for i in range(demos):
            name = f"demo_{i}"
            if name != first:
                data.copy(data[first], name)
        if first not in {f"demo_{i}" for i in range(demos)}:
            del data[first]
        data.attrs["total"] = demos
        if "mask" in f:
            del f["mask"]


async def load(
    base: str,
    tokens: list[str],
    campaign: int,
    segments: list[int],
    seconds: float,
    client: str,
    attacker: bool = False,
    import_job: int | None = None,
    rate: float | None = None,
    warmup: float = 0.0,
) -> dict:
    lat: list[float] = []
    acked: list[int] = []
    rng = np.random.default_rng(0)
    t0 = time.perf_counter()
    until = [t0 + seconds]
    WARM_UNTIL[0] = t0 + warmup
    watcher = asyncio.ensure_future(watch_import(base, import_job, until)) if import_job else None
    loop_fn = raw_client_loop if client == "raw" else httpx_client_loop
    orders = [[int(s) for s in rng.permutation(segments)] for _ in tokens]
    if rate is None:
        tasks = [
            loop_fn(base, tok, campaign, order, until, lat, acked)
            for tok, order in zip(tokens, orders, strict=True)
        ]
    else:  # every client at rate / clients, their send times spread evenly over one interval
        interval = len(tokens) / rate
        tasks = [
            raw_client_loop(
                base, tok, campaign, order, until, lat, acked, (t0 + i * interval / len(tokens), interval)
            )
            for i, (tok, order) in enumerate(zip(tokens, orders, strict=True))
        ]
    attack, pool = None, None
    if attacker:  # its own process: its sends must not hold the honest clients' event loop
        pool = concurrent.futures.ProcessPoolExecutor(1, mp_context=multiprocessing.get_context("spawn"))
        attack = asyncio.get_running_loop().run_in_executor(
            pool, run_attacker, base, tokens[0], campaign, segments[0], seconds
        )
    errors = sum(await asyncio.gather(*tasks))
    attack_codes = None
    if attack is not None:
        attack_codes = await attack
        assert pool is not None
        pool.shutdown()
    PHASE[0] = "load"
    if watcher is not None:
        await watcher
    wall = time.perf_counter() - t0
    ms = np.array([t for t, p in lat if p != "warmup"]) * 1000
    phases = {}
    for phase in sorted({p for _, p in lat}):
        during = np.array([t for t, p in lat if p == phase]) * 1000
        phases[phase] = {
            "requests": len(during),
            "p50_ms": round(float(np.percentile(during, 50)), 2),
            "p99_ms": round(float(np.percentile(during, 99)), 2),
            "max_ms": round(float(during.max()), 2),
        }
    return {
        "phases": phases,
        "requests": len(ms),
        "acknowledged": len(acked),
        "errors": errors,
        "wall_s": round(wall, 2),
        "labels_per_s": round(len(acked) / wall, 1),
        "warmup_s": warmup,
        "p50_ms": round(float(np.percentile(ms, 50)), 2),
        "p90_ms": round(float(np.percentile(ms, 90)), 2),
        "p99_ms": round(float(np.percentile(ms, 99)), 2),
        "max_ms": round(float(ms.max()), 2),
        "acked_ids": acked,
        **({"attacker_status_codes": attack_codes} if attack_codes is not None else {}),
    }


def start_import(base: str, path: Path, worker: subprocess.Popen, log: Path) -> dict:
    """Register ``path`` (a background import, once the worker is up); the answer's time and ids."""
    admin = {"Authorization": f"Bearer {ADMIN}"}
    end = time.perf_counter() + 120
    while "ready." not in log.read_text():  # Celery's "celery@host ready." once it takes tasks
        assert worker.poll() is None and time.perf_counter() < end, log.read_text()[-2000:]
        time.sleep(0.2)
    t0 = time.perf_counter()
    r = httpx.post(f"{base}/api/datasets", json={"path": str(path), "name": "big"}, headers=admin, timeout=60)
    answer_ms = (time.perf_counter() - t0) * 1000
    assert r.status_code == 202, r.text
    return {"answer_ms": round(answer_ms, 1), "job": r.json()["import_job_id"], "t0": time.perf_counter()}


def finish_import(base: str, importing: dict, timeout_s: float = 1800) -> dict:
    """How far the import got during the load, then its end (waited for)."""
    admin = {"Authorization": f"Bearer {ADMIN}"}
    url = f"{base}/api/jobs/{importing['job']}"
    during = httpx.get(url, headers=admin).json()["progress"]
    end = time.perf_counter() + timeout_s
    while (job := httpx.get(url, headers=admin).json())["status"] in ("queued", "running"):
        assert time.perf_counter() < end, "the import did not end"
        time.sleep(0.5)
    return {
        "answer_ms": importing["answer_ms"],
        "progress_when_load_ended": round(float(during), 3),
        "status": job["status"],
        "error": job["error"],
        "wall_s": round(time.perf_counter() - importing["t0"], 1),
        "demos": (job["result"] or {}).get("demos"),
    }


async def watch_import(base: str, job_id: int, until: list[float]) -> None:
    """Tag the load with the import's phase; end the load when the import ends."""
    async with httpx.AsyncClient(base_url=base, headers={"Authorization": f"Bearer {ADMIN}"}) as c:
        while time.perf_counter() < until[0]:
            job = (await c.get(f"/api/jobs/{job_id}")).json()
            if job["status"] not in ("queued", "running"):
                PHASE[0] = "after"
                until[0] = time.perf_counter()
                return
            PHASE[0] = "rows" if job["progress"] > 0 else "checking"
            await asyncio.sleep(0.2)


def stored_labels(url: str) -> set[int]:
    """Ids of the labels in the database after the run."""
    from sqlalchemy import create_engine, select

    from backend.db.models import ProgressLabel

    engine = create_engine(url)
    with engine.connect() as conn:
        ids = set(conn.scalars(select(ProgressLabel.id).where(ProgressLabel.deleted_at.is_(None))))
    engine.dispose()
    return {int(i) for i in ids}


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--clients", type=int, default=32)
    ap.add_argument("--seconds", type=float, default=30.0)
    ap.add_argument("--database", choices=("sqlite", "postgres"), default="sqlite")
    ap.add_argument("--workers", type=int, default=1, help="uvicorn worker processes")
    ap.add_argument("--client", choices=("raw", "httpx"), default="raw", help="load generator")
    ap.add_argument("--no-access-log", action="store_true", help="start phirl api --no-access-log")
    ap.add_argument("--attacker", action="store_true", help="oversized bodies and bad keys meanwhile")
    ap.add_argument("--import-demos", type=int, default=0, help="a background import of N demos meanwhile")
    ap.add_argument(
        "--warmup", type=float, default=0.0, help="seconds at the start left out of the totals (own phase)"
    )
    ap.add_argument(
        "--rate",
        type=float,
        default=None,
        help="labels/s in all, sent at fixed times (open loop; raw client)",
    )
    args = ap.parse_args()
    from backend.db.migrate import upgrade
    from phirl.demos.generate import generate_fastlift
    from phirl.demos.hdf5 import write_dataset

    OUT.mkdir(exist_ok=True)
    with tempfile.TemporaryDirectory() as tmp:
        root = Path(tmp)
        demos = root / "load.hdf5"
        write_dataset(demos, generate_fastlift("mh", 400, seed=0, full_horizon=True))
        url, schema = database(args.database, root)
        try:
            upgrade(url)
            port = free_port()
            env = {
                **os.environ,
                "PHIRL_DATABASE_URL": url,
                "PHIRL_DATA_DIR": str(root / "data"),
                "PHIRL_ADMIN_TOKEN": ADMIN,
                "PHIRL_BROKER_URL": f"sqla+sqlite:///{root / 'broker.db'}",
                "PHIRL_MAX_DATASET_GB": "64",
                # the load's own dataset is registered in its request; the big one in the background
                "PHIRL_IMPORT_INLINE_MB": str((demos.stat().st_size >> 20) + 1),
            }
            worker = None
            if args.import_demos:
                many_demos_file(root / "big.hdf5", args.import_demos)
                assert (root / "big.hdf5").stat().st_size >> 20 > (demos.stat().st_size >> 20) + 1
                log = (root / "worker.log").open("w")
                worker = subprocess.Popen(
                    [sys.executable, "-m", "backend.cli", "worker"], env=env, stdout=log, stderr=log
                )
            cmd = [
                sys.executable,
                "-m",
                "backend.cli",
                "api",
                "--port",
                str(port),
                "--workers",
                str(args.workers),
                *(["--no-access-log"] if args.no_access_log else []),
            ]
            server = subprocess.Popen(cmd, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
            base = f"http://127.0.0.1:{port}"
            try:
                for _ in range(100):
                    try:
                        if httpx.get(f"{base}/api/health", timeout=1).status_code == 200:
                            break
                    except httpx.HTTPError:
                        time.sleep(0.2)
                campaign, tokens, segments = seed(base, demos, args.clients)
                importing = (
                    start_import(base, root / "big.hdf5", worker, root / "worker.log")
                    if worker is not None
                    else None
                )
                cpu_before = cpu_seconds(server.pid)
                result = asyncio.run(
                    load(
                        base,
                        tokens,
                        campaign,
                        segments,
                        args.seconds,
                        args.client,
                        args.attacker,
                        importing["job"] if importing else None,
                        args.rate,
                        args.warmup,
                    )
                )
                result["server_cpu_s"] = round(cpu_seconds(server.pid) - cpu_before, 2)
                if importing is not None:
                    result["import"] = finish_import(base, importing)
            finally:
                server.terminate()
                server.wait(timeout=30)
                if worker is not None:
                    worker.terminate()
                    worker.wait(timeout=60)
            stored = stored_labels(url)
        finally:
            drop_schema(schema)
    acked = set(result.pop("acked_ids"))
    result.update(
        database=args.database,
        clients=args.clients,
        uvicorn_workers=args.workers,
        client=args.client,
        access_log=not args.no_access_log,
        attacker=args.attacker,
        import_demos=args.import_demos,
        rate=args.rate,
        stored=len(stored),
        # acknowledged ids missing from the database, and rows nobody was told about
        lost=len(acked - stored),
        extra_rows=len(stored - acked),
        # the server's CPU per acknowledged label over the whole load (warm-up included)
        server_cpu_ms_per_label=round(1000 * result["server_cpu_s"] / max(len(acked), 1), 3),
    )
    tag = (
        "_attacker" * args.attacker
        + "_import" * bool(args.import_demos)
        + (f"_rate{args.rate:g}" if args.rate else "")
    )
    (OUT / f"api_load_{args.database}{tag}.json").write_text(json.dumps(result, indent=2))
    print(json.dumps(result, indent=2))


if __name__ == "__main__":
    main()
