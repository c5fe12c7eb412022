"""StopWatch: a stop raised into a job's thread that lands inside library code still stops it.

A cancel in CI came out of a job as ``failed``: the stop landed in a database write (psycopg
mid-commit) and the write's clean-up raised an ordinary error in its place. These tests drive a
:class:`StopWatch` with a hand-set ``check`` in a thread of their own; no database, no Celery.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable
from typing import Any

from worker.stopping import JobCancelled, JobInterrupted, StopWatch, raise_in_thread


class Job:
    """A thread running ``body(watch)`` under a StopWatch whose check says ``self.stop``."""

    def __init__(self, body: Callable[[StopWatch], None], refire_s: float = 5.0) -> None:
        self.stop: type[BaseException] | None = None
        self.outcome: Any = None
        self.fired: Any = None
        self.events: list[str] = []
        self.thread = threading.Thread(target=self._run, args=(body, refire_s), daemon=True)

    def start(self) -> None:
        self.thread.start()

    def _run(self, body: Callable[[StopWatch], None], refire_s: float) -> None:
        watch = StopWatch(lambda: self.stop, poll_s=0.02, refire_s=refire_s)
        try:
            with watch:
                body(watch)
            self.outcome = "returned"
        except BaseException as exc:  # what the runner sees
            self.outcome = type(exc)
        self.fired = watch.fired

    def ended_within(self, seconds: float) -> None:
        self.thread.join(timeout=seconds)
        assert not self.thread.is_alive(), f"still running after {seconds} s"


def spin(seconds: float = 30.0) -> None:
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        time.sleep(0.005)


def test_a_stop_is_raised_in_the_job_s_thread() -> None:
    job = Job(lambda _watch: spin())
    job.start()
    time.sleep(0.1)
    job.stop = JobInterrupted
    job.ended_within(2)
    assert job.outcome is JobInterrupted and job.fired is JobInterrupted


def test_a_stop_waits_for_a_shielded_write_to_end() -> None:
    def body(watch: StopWatch) -> None:
        with watch.shield():
            job.events.append("write begins")
            time.sleep(0.1)
            job.stop = JobCancelled  # asked while the write is half-done
            spin(0.5)
            job.events.append("write ends")
        job.events.append("after the write")  # never reached: the stop is raised as it ends
        spin()

    job = Job(body)
    job.start()
    job.ended_within(5)
    assert job.outcome is JobCancelled
    assert job.events == ["write begins", "write ends"]


def test_a_stop_a_library_turned_into_its_own_error_is_still_known_as_the_stop() -> None:
    def body(_watch: StopWatch) -> None:
        try:
            spin()
        except BaseException as exc:  # e.g. a rollback that fails on a connection cut mid-commit
            raise RuntimeError("the connection is in a bad state") from exc

    job = Job(body)
    job.start()
    time.sleep(0.1)
    job.stop = JobCancelled
    job.ended_within(2)
    assert job.outcome is RuntimeError and job.fired is JobCancelled  # the runner reports a cancel


def test_a_swallowed_stop_is_raised_again() -> None:
    def body(_watch: StopWatch) -> None:
        try:
            spin()
        except JobCancelled:  # e.g. landed in a __del__, whose errors Python only prints
            job.events.append("swallowed")
        spin()

    job = Job(body, refire_s=0.3)

    job.start()
    time.sleep(0.1)
    job.stop = JobCancelled
    t0 = time.monotonic()
    job.ended_within(3)
    assert job.events == ["swallowed"] and job.outcome is JobCancelled
    assert time.monotonic() - t0 >= 0.25  # the second one came after refire_s


def test_after_disarm_no_stop_lands() -> None:
    def body(watch: StopWatch) -> None:
        watch.disarm()  # the job's clean-up begins
        job.stop = JobCancelled
        spin(0.5)  # ten polls: none raises

    job = Job(body)
    job.start()
    job.ended_within(3)
    assert job.outcome == "returned" and job.fired is None


def test_a_stop_that_lands_inside_disarm_does_not_escape_it() -> None:
    # Fired while the job's thread waited for the watch's lock in disarm(): it lands in there.
    def body(watch: StopWatch) -> None:
        watch._lock.acquire()  # the watcher "holds" the lock
        ready = threading.Event()

        def fire() -> None:
            ready.wait()
            time.sleep(0.1)  # the job's thread is blocked in disarm() by now
            raise_in_thread(job.thread.ident, JobCancelled)  # type: ignore[arg-type]
            watch._lock.release()

        threading.Thread(target=fire).start()
        ready.set()
        watch.disarm()
        job.events.append("disarmed")
        spin(0.5)  # and no stop comes after it

    job = Job(body)
    job.start()
    job.ended_within(5)
    assert job.events == ["disarmed"] and job.outcome == "returned"
