"""Stopping a running job from outside its thread: a cancel request, or the worker's shutdown.

A :class:`StopWatch` runs beside the job's thread, asks ``check`` every ``poll_s`` whether the job
must stop (reading its row, writing its heartbeat) and, when it must, raises
:class:`JobCancelled` or :class:`JobInterrupted` in the job's thread, whatever phase the job is in.

An exception raised into a thread can land inside library code, and three things can go wrong
there; each has its remedy here:

- it lands in a database write, which is left half-done (a psycopg connection mid-commit whose
  rollback then fails): the job's own writes run under :meth:`StopWatch.shield`, and a stop that
  comes meanwhile waits for the write to end;
- the library turns it into an ordinary error (a rollback that fails, an ``except BaseException``
  that wraps): :attr:`StopWatch.fired` still says the stop came, and the runner reports the stop,
  not a failure;
- the library swallows it (a ``__del__``, an ``except BaseException: pass``): the stop is raised
  again every ``refire_s`` until the job ends.
"""

from __future__ import annotations

import ctypes
import threading
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from types import TracebackType


class JobCancelled(BaseException):
    """Raised inside a run when its job was asked to stop.

    A ``BaseException``, as ``KeyboardInterrupt``: the library's ``except Exception`` handlers
    (a scene that fails to load, a trial that fails) must not take a stop for an error.
    """


class JobInterrupted(BaseException):
    """Raised inside a run when its worker is shutting down: the job goes back to the queue."""


#: Set when this worker process is asked to stop (``worker.tasks`` sets it on Celery's
#: ``worker_shutting_down``): a running job stops within a second and is queued again, to go on
#: from its last checkpoint on the next worker, instead of holding the shutdown for its whole run.
SHUTTING_DOWN = threading.Event()

Stop = type[BaseException]


def raise_in_thread(thread_id: int, exc: Stop | None) -> None:
    """Raise ``exc`` in thread ``thread_id`` at its next Python instruction.

    CPython's ``PyThreadState_SetAsyncExc`` (what a debugger's "interrupt" does): the thread need
    not poll anything, so a job stops in whatever phase it is in. A blocking C call (a sleep, a
    read) finishes first; the job's waits are short (an env step, an evaluation episode).
    """
    # None withdraws one that has not landed yet (a NULL exception).
    what = ctypes.py_object(exc) if exc is not None else None
    ctypes.pythonapi.PyThreadState_SetAsyncExc(ctypes.c_ulong(thread_id), what)


class StopWatch:
    """Raises a stop into the thread that made it once ``check`` names one (see the module).

    Use it as a context manager around the job; :meth:`disarm` (also on leaving) ends it, after
    which the job's end is its own (its clean-up runs without interruption).
    """

    def __init__(self, check: Callable[[], Stop | None], poll_s: float, refire_s: float = 5.0) -> None:
        self.check = check
        self.poll_s = poll_s
        self.refire_s = refire_s
        #: The stop raised into the job's thread (or waiting for a shield to end), if any.
        self.fired: Stop | None = None
        self._target = threading.get_ident()
        self._lock = threading.Lock()
        self._done = False
        self._shielded = 0
        self._pending: Stop | None = None
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._watch, name="stop-watch", daemon=True)

    def __enter__(self) -> StopWatch:
        # The watch waits poll_s before its first look, so no stop can land before this returns.
        self._thread.start()
        return self

    def __exit__(
        self, _t: type[BaseException] | None, _e: BaseException | None, _tb: TracebackType | None
    ) -> None:
        try:
            self.disarm()
        finally:
            self._stop.set()
            self._thread.join(timeout=5)

    def _watch(self) -> None:
        fired_at = 0.0
        while not self._stop.wait(self.poll_s):
            try:
                reason = self.check()  # also the heartbeat: it goes on while a stop is swallowed
            except Exception:  # a missed read is retried; the job itself reports real errors
                reason = None
            reason = self.fired or reason
            if reason is None or (self.fired is not None and time.monotonic() - fired_at < self.refire_s):
                continue
            with self._lock:
                if self._done:
                    return
                self.fired, fired_at = reason, time.monotonic()  # before it can land
                if self._shielded:
                    self._pending = reason  # raised when the shielded write ends
                else:
                    raise_in_thread(self._target, reason)

    @contextmanager
    def shield(self) -> Iterator[None]:
        """A stop that comes while the job's thread is inside waits until it leaves.

        For the job's own short writes (progress, heartbeat, results): they are never cut in half.
        In other threads it does nothing.
        """
        if threading.get_ident() != self._target:
            yield
            return
        entered = False
        try:
            with self._lock:
                self._shielded, entered = self._shielded + 1, True
            yield
        finally:
            with self._lock:
                self._shielded -= 1 if entered else 0
                reason = self._pending if not self._shielded and not self._done else None
                if reason is not None:
                    self._pending = None
            if reason is not None:
                raise reason()

    def disarm(self) -> None:
        """No stop from here on; one raised that has not landed yet is withdrawn.

        A stop can land inside this call (fired while it waited for the lock); it is taken here,
        and the call repeated, so that disarming always completes. ``fired`` still records it.
        """
        while True:
            try:
                with self._lock:
                    self._done = True
                    self._pending = None
                    raise_in_thread(self._target, None)
                return
            except (JobCancelled, JobInterrupted):
                continue
