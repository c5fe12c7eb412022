"""A thread waiting on an env process stays interruptible (a job's cancel lands within 0.1 s).

Was: ``Connection.recv`` blocked in C for the whole rollout, so an exception raised into the
job's thread (``worker.stopping.raise_in_thread``) waited seconds for the env's answer.
"""

from __future__ import annotations

import ctypes
import multiprocessing as mp
import threading
import time

from phirl.common.vec_env import _recv


class Stop(BaseException):
    pass


def test_an_exception_reaches_a_thread_waiting_on_a_pipe() -> None:
    here, there = mp.Pipe()
    outcome: list[object] = []

    def wait() -> None:
        try:
            outcome.append(_recv(here))
        except Stop:
            outcome.append("stopped")

    thread = threading.Thread(target=wait)
    thread.start()
    time.sleep(0.3)  # well inside the wait: nothing is ever sent
    t0 = time.monotonic()
    # what worker.stopping.raise_in_thread does on a cancel
    ctypes.pythonapi.PyThreadState_SetAsyncExc(ctypes.c_ulong(thread.ident), ctypes.py_object(Stop))
    thread.join(timeout=5)
    assert outcome == ["stopped"] and time.monotonic() - t0 < 1.0
    there.send("late")
    assert _recv(here) == "late"  # and it still receives normally
