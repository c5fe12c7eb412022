"""Keep a child process running (``phirl up``'s embedded worker), and end a child with its parent.

:class:`Supervisor` starts the command, starts it again when it dies (a crash, SIGKILL, the OOM
killer, a plain ``kill``), waiting longer after each quick death, and stops it on
:meth:`Supervisor.close`. The child runs in its own session, so a terminal's Ctrl-C reaches only
the parent, which then stops it: any other end of the child is a death, whatever its exit code.
:func:`exit_with_parent` is the child's half: when the process that started it is gone (even by
SIGKILL, which runs no clean-up), the child sends itself SIGTERM and shuts down as it would on
Ctrl-C, instead of living on as an orphan.
"""

from __future__ import annotations

import os
import signal
import subprocess
import threading
import time
from collections.abc import Callable, Sequence

#: The environment variable a supervised child finds its parent's pid in.
PARENT_PID_ENV = "PHIRL_PARENT_PID"


class Supervisor:
    """Runs ``cmd`` in a thread until :meth:`close`, starting it again whenever it dies."""

    def __init__(
        self,
        cmd: Sequence[str],
        env: dict[str, str] | None = None,
        name: str = "worker",
        on_event: Callable[[str], None] = print,
        backoff_s: float = 1.0,
        max_backoff_s: float = 30.0,
    ) -> None:
        self.cmd = list(cmd)
        self.env = {**(env if env is not None else os.environ), PARENT_PID_ENV: str(os.getpid())}
        self.name = name
        self.on_event = on_event
        self.backoff_s, self.max_backoff_s = backoff_s, max_backoff_s
        #: The running child (None between a death and its restart).
        self.proc: subprocess.Popen[bytes] | None = None
        #: How many times the child was started.
        self.starts = 0
        self._stop = threading.Event()
        self._lock = threading.Lock()
        self._thread = threading.Thread(target=self._loop, name=f"supervise-{name}", daemon=True)

    def start(self) -> None:
        """Start the child now and watch it from a thread."""
        self._spawn()
        self._thread.start()

    def _spawn(self) -> bool:
        with self._lock:  # close() never misses a child started at the same moment
            if self._stop.is_set():
                return False
            # Its own session: Ctrl-C in the terminal reaches the parent alone, which stops it.
            self.proc = subprocess.Popen(self.cmd, env=self.env, start_new_session=True)
            self.starts += 1
        self.on_event(f"{self.name} started (pid {self.proc.pid})")
        return True

    def _loop(self) -> None:
        delay = self.backoff_s / 2  # the first quick death waits backoff_s
        while True:
            proc = self.proc
            assert proc is not None
            started = time.monotonic()
            code = proc.wait()
            if self._stop.is_set():
                return
            # A child that dies at once (a bad setting, the database away) is retried ever more
            # slowly; one that ran a while comes back at once.
            lived = time.monotonic() - started
            delay = self.backoff_s if lived > 60 else min(delay * 2, self.max_backoff_s)
            how = f"signal {-code}" if code < 0 else f"exit {code}"
            self.on_event(f"{self.name} died ({how}); starting it again in {delay:.1f} s")
            if self._stop.wait(delay) or not self._spawn():
                return

    def close(self, timeout: float = 30.0) -> None:
        """Stop the child (SIGTERM, SIGKILL after ``timeout`` s) and stop restarting it."""
        with self._lock:
            self._stop.set()
            proc = self.proc
        if proc is not None and proc.poll() is None:
            proc.terminate()
            try:
                proc.wait(timeout=timeout)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait()
        if self._thread.is_alive():
            self._thread.join(timeout=5)


def exit_with_parent(poll_s: float = 1.0) -> threading.Thread | None:
    """In a supervised child: SIGTERM to itself once the parent named in the environment is gone.

    Returns the watching thread, or None when this process was not started by a
    :class:`Supervisor`.
    """
    raw = os.environ.pop(PARENT_PID_ENV, "")  # not handed on to this process's own children
    if not raw.isdigit() or int(raw) != os.getppid():
        return None
    parent = int(raw)

    def watch() -> None:
        # Orphans are re-parented (to init or a subreaper): the parent pid changes.
        while os.getppid() == parent:
            time.sleep(poll_s)
        os.kill(os.getpid(), signal.SIGTERM)

    thread = threading.Thread(target=watch, name="exit-with-parent", daemon=True)
    thread.start()
    return thread
