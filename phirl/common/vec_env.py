"""Envs in as many processes as there are cores, several envs per process.

SB3's ``SubprocVecEnv`` starts one process per env. With more envs than cores (8 robosuite envs on
a 2-core worker), the extra processes only add pipe round trips and context switches. Here env
``i`` of ``n`` lives in process ``i * p // n`` of ``p``, and a process steps its envs one after the
other; what each env sees (seed, actions, auto-reset, ``terminal_observation``) is exactly what
``SubprocVecEnv`` and ``DummyVecEnv`` give it, so a run's numbers do not depend on ``p``.

:func:`available_cores` is the number to size ``p`` (and a worker) by: the CPUs this process may
run on, capped by a cgroup CPU quota (``docker run --cpus``, compose ``cpus:``).
"""

from __future__ import annotations

import math
import multiprocessing as mp
import os
from collections.abc import Callable, Sequence
from functools import partial
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
from stable_baselines3.common.vec_env.base_vec_env import (
    VecEnv,
    VecEnvIndices,
    VecEnvObs,
    VecEnvStepReturn,
)
from stable_baselines3.common.vec_env.subproc_vec_env import _stack_obs

# The env processes' side lives in a module that imports neither torch nor SB3 (about 180 MB
# resident in each process otherwise).
from phirl.common.env_worker import EnvBuildError, Pickled, seeded_env
from phirl.common.env_worker import episode_worker as _episode_worker
from phirl.common.env_worker import vec_worker as _worker

#: How long a wait for an env process blocks in C before Python runs again (see :func:`_recv`).
RECV_SLICE_S = 0.1


def _recv(remote: Any) -> Any:
    """``remote.recv()``, waiting in slices so the waiting thread stays interruptible.

    A plain ``recv`` blocks in C for as long as the env process takes (a whole rollout: seconds);
    an exception raised into the thread meanwhile (a job's cancel, ``worker.runner``) would wait
    for it. Polling in slices of :data:`RECV_SLICE_S` lets it land within that.
    """
    while not remote.poll(RECV_SLICE_S):
        pass
    return remote.recv()


def available_cores(cgroup_root: str | os.PathLike[str] = "/sys/fs/cgroup") -> int:
    """CPUs this process may use: its affinity, capped by a cgroup v2 (or v1) CPU quota."""
    cores = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else (os.cpu_count() or 1)
    root = Path(cgroup_root)
    quota: float | None = None
    try:
        v2 = root / "cpu.max"
        if v2.is_file():
            limit, period = v2.read_text().split()[:2]
            if limit != "max":
                quota = int(limit) / int(period)
        elif (root / "cpu" / "cpu.cfs_quota_us").is_file():
            limit_us = int((root / "cpu" / "cpu.cfs_quota_us").read_text())
            period_us = int((root / "cpu" / "cpu.cfs_period_us").read_text())
            if limit_us > 0:
                quota = limit_us / period_us
    except (OSError, ValueError):
        quota = None
    if quota is not None:
        cores = min(cores, max(1, math.ceil(quota)))
    return max(1, cores)


def _groups(n_envs: int, processes: int) -> list[list[int]]:
    """Env indices per process: contiguous, sizes differing by at most one."""
    return [list(range(g * n_envs // processes, (g + 1) * n_envs // processes)) for g in range(processes)]


def _shut_down(remotes: Sequence[Any], processes: Sequence[Any]) -> None:
    """Ask each env process to close its envs, join it, close the pipes."""
    for remote in remotes:
        remote.send(("close", None))
    for process in processes:
        process.join()
    for remote in remotes:
        remote.close()


def subproc_vec_env(
    make: Callable[[], gym.Env], n_envs: int, seed: int | None = None, processes: int | None = None
) -> GroupedSubprocVecEnv:
    """SB3's ``make_vec_env(make, n_envs, seed, vec_env_cls=GroupedSubprocVecEnv)``, torch-free.

    The same seeding (env ``i``'s first reset with ``seed + i``, its action space seeded with
    ``seed + i``), without SB3's ``Monitor`` wrapper, whose episode statistics the trainer keeps
    itself; SB3's env constructors would make every env process import torch and SB3.
    """
    fns = [partial(seeded_env, make, None if seed is None else seed + i) for i in range(n_envs)]
    venv = GroupedSubprocVecEnv(fns, processes=processes)
    venv.seed(seed)
    return venv


class GroupedSubprocVecEnv(VecEnv):
    """``n`` envs in ``processes`` subprocesses (default: one per available core, at most ``n``).

    A drop-in for ``SubprocVecEnv`` (same seeding, resets and infos); ``processes=n`` is the same
    layout as ``SubprocVecEnv``. Start method as SB3's: forkserver where there is one, else spawn.
    """

    def __init__(
        self,
        env_fns: list[Callable[[], gym.Env]],
        processes: int | None = None,
        start_method: str | None = None,
    ) -> None:
        n_envs = len(env_fns)
        processes = max(1, min(n_envs, processes or available_cores()))
        self.groups = _groups(n_envs, processes)
        #: env index -> (process, index within it)
        self._where = [(g, j) for g, group in enumerate(self.groups) for j in range(len(group))]
        if start_method is None:
            start_method = "forkserver" if "forkserver" in mp.get_all_start_methods() else "spawn"
        ctx = mp.get_context(start_method)
        self.waiting = False
        self.closed = False
        self._broken = False
        self.remotes, work_remotes = zip(*[ctx.Pipe() for _ in range(processes)], strict=True)
        self.processes = []
        for work, remote, group in zip(work_remotes, self.remotes, self.groups, strict=True):
            fns = Pickled([env_fns[i] for i in group])
            process = ctx.Process(target=_worker, args=(work, remote, fns), daemon=True)  # type: ignore[attr-defined]
            process.start()
            self.processes.append(process)
            work.close()
        for remote in self.remotes:
            remote.send(("get_spaces", None))
        answers = [_recv(remote) for remote in self.remotes]
        failed = [a for a in answers if isinstance(a, EnvBuildError)]
        if failed:
            for process in self.processes:
                process.join(timeout=5)
                if process.is_alive():
                    process.terminate()
            raise ValueError(f"an env process could not build its envs: {failed[0]}")
        observation_space, action_space = answers[0]
        super().__init__(n_envs, observation_space, action_space)

    def step_async(self, actions: np.ndarray) -> None:
        """Send each process its envs' actions."""
        for remote, group in zip(self.remotes, self.groups, strict=True):
            remote.send(("step", [actions[i] for i in group]))
        self.waiting = True

    def step_wait(self) -> VecEnvStepReturn:
        """Gather the step results, in env order."""
        results = [r for remote in self.remotes for r in _recv(remote)]
        self.waiting = False
        obs, rews, dones, infos, self.reset_infos = zip(*results, strict=True)  # type: ignore[assignment]
        return _stack_obs(obs, self.observation_space), np.stack(rews), np.stack(dones), infos  # type: ignore[return-value]

    def rollout_async(
        self, params: dict[str, np.ndarray], n_steps: int, seed: tuple[int, ...], gamma: float
    ) -> None:
        """Have every process collect ``n_steps`` steps of its envs with a NumPy copy of the policy.

        See :func:`phirl.common.collector.rollout`; env ``i``'s action noise is seeded by
        ``(*seed, i)``, so a run's numbers do not depend on how many processes there are.
        """
        for remote, group in zip(self.remotes, self.groups, strict=True):
            remote.send(("rollout", (params, n_steps, [(*seed, i) for i in group], gamma)))
        self.waiting = True

    def rollout_wait(self) -> list[dict[str, Any]]:
        """Each process's rollout, in process (so env) order.

        If receiving fails part-way (a process died, the caller was interrupted), the pipes are
        out of step: the vec env is marked broken and :meth:`close` terminates its processes.
        """
        parts = []
        try:
            for remote in self.remotes:
                parts.append(_recv(remote))
        except BaseException:
            self._broken = True
            raise
        finally:
            self.waiting = False
        return parts

    def reset(self) -> VecEnvObs:
        """Reset every env with its pending seed and options (used once, as in SB3)."""
        for remote, group in zip(self.remotes, self.groups, strict=True):
            remote.send(("reset", [(self._seeds[i], self._options[i]) for i in group]))
        results = [r for remote in self.remotes for r in _recv(remote)]
        obs, self.reset_infos = zip(*results, strict=True)  # type: ignore[assignment]
        self._reset_seeds()
        self._reset_options()
        return _stack_obs(obs, self.observation_space)

    def close(self) -> None:
        """Close the envs and join the processes (terminated, if their pipes are out of step)."""
        if self.closed:
            return
        if self._broken:
            for process in self.processes:
                process.terminate()
                process.join()
            for remote in self.remotes:
                remote.close()
            self.closed = True
            return
        if self.waiting:
            for remote in self.remotes:
                _recv(remote)
        _shut_down(self.remotes, self.processes)
        self.closed = True

    def get_images(self) -> Sequence[np.ndarray | None]:
        """Each env's ``render()``."""
        for remote in self.remotes:
            remote.send(("render", None))
        return [img for remote in self.remotes for img in _recv(remote)]

    def _ask(self, cmd: str, indices: VecEnvIndices, *data: Any) -> list[Any]:
        """Send ``cmd`` to the processes holding ``indices``; answers in the order of ``indices``."""
        wanted = list(self._get_indices(indices))
        per: dict[int, list[int]] = {}
        for i in wanted:
            g, j = self._where[i]
            per.setdefault(g, []).append(j)
        for g, local in per.items():
            self.remotes[g].send((cmd, (*data, local)))
        answers = {g: iter(_recv(self.remotes[g])) for g in per}
        return [next(answers[self._where[i][0]]) for i in wanted]

    def has_attr(self, attr_name: str) -> bool:
        """Whether every env has ``attr_name``."""
        for remote in self.remotes:
            remote.send(("has_attr", attr_name))
        return all([_recv(remote) for remote in self.remotes])

    def get_attr(self, attr_name: str, indices: VecEnvIndices = None) -> list[Any]:
        """An attribute of each env (see ``VecEnv``)."""
        return self._ask("get_attr", indices, attr_name)

    def set_attr(self, attr_name: str, value: Any, indices: VecEnvIndices = None) -> None:
        """Set an attribute in each env (see ``VecEnv``)."""
        self._ask("set_attr", indices, attr_name, value)

    def env_method(
        self, method_name: str, *method_args: Any, indices: VecEnvIndices = None, **method_kwargs: Any
    ) -> list[Any]:
        """Call a method of each env (see ``VecEnv``)."""
        return self._ask("env_method", indices, method_name, method_args, method_kwargs)

    def env_is_wrapped(self, wrapper_class: type[gym.Wrapper], indices: VecEnvIndices = None) -> list[bool]:
        """Whether each env is wrapped by ``wrapper_class``."""
        return self._ask("is_wrapped", indices, wrapper_class)


class EpisodePool:
    """Whole seeded episodes in subprocesses, one env each: evaluation on every core.

    :meth:`run` plays one episode per seed (``reset(seed=s)``, then the policy's action for each
    observation until the episode ends) and returns per-seed results in the order of ``seeds``.
    The policy sees one observation at a time, as in a sequential evaluation on one env, so each
    episode's numbers are the same as there; only the wall time differs. While one process steps,
    the main process computes the next action for another that has answered.
    """

    #: Command prefix: "" for the pool's own processes, "eval_" in a vec env's (:meth:`sharing`).
    _prefix = ""

    @classmethod
    def sharing(cls, venv: GroupedSubprocVecEnv, env_fn: Callable[[], gym.Env]) -> EpisodePool:
        """A pool in ``venv``'s own processes, each building one more env for evaluation.

        ``env_fn`` makes it, beside the process's training envs: no new processes, one env's
        memory each.

        The vec env must not be stepping or collecting while the pool runs episodes.
        """
        pool = cls.__new__(cls)
        pool._venv = venv
        pool.remotes = venv.remotes
        pool.processes = []
        pool._prefix = "eval_"
        for remote in venv.remotes:
            remote.send(("eval_env", Pickled(env_fn)))
        for remote in venv.remotes:
            _recv(remote)
        pool.closed = False
        return pool

    def __init__(
        self, env_fn: Callable[[], gym.Env], processes: int | None = None, start_method: str | None = None
    ) -> None:
        processes = max(1, processes or available_cores())
        if start_method is None:
            start_method = "forkserver" if "forkserver" in mp.get_all_start_methods() else "spawn"
        ctx = mp.get_context(start_method)
        self.remotes, work_remotes = zip(*[ctx.Pipe() for _ in range(processes)], strict=True)
        self.processes = []
        for work, remote in zip(work_remotes, self.remotes, strict=True):
            process = ctx.Process(target=_episode_worker, args=(work, remote, Pickled(env_fn)), daemon=True)  # type: ignore[attr-defined]
            process.start()
            self.processes.append(process)
            work.close()
        self.closed = False

    def run(
        self,
        policy: Callable[[np.ndarray], np.ndarray],
        seeds: Sequence[int],
        on_episode: Callable[[int], None] | None = None,
    ) -> list[tuple[float, bool]]:
        """``(return, ever succeeded)`` of one episode per seed, in the order of ``seeds``."""
        if self.closed:
            raise RuntimeError("the episode pool is closed")
        results: list[tuple[float, bool] | None] = [None] * len(seeds)
        todo = iter(range(len(seeds)))
        # Per busy remote: [episode index, return so far, succeeded yet, waiting for a reset]
        busy: dict[Any, list[Any]] = {}
        owed: set[Any] = set()  # remotes sent a command whose answer is not read yet

        def start(remote: Any) -> None:
            index = next(todo, None)
            if index is not None:
                busy[remote] = [index, 0.0, False, True]
                remote.send((f"{self._prefix}reset", int(seeds[index])))
                owed.add(remote)

        try:
            for remote in self.remotes:
                start(remote)
            self._play(policy, busy, owed, results, start, on_episode)
        finally:
            self._settle(owed)
        return [r for r in results if r is not None]

    def run_in_workers(
        self,
        params: dict[str, np.ndarray],
        seeds: Sequence[int],
        on_episode: Callable[[int], None] | None = None,
    ) -> list[tuple[float, bool]]:
        """As :meth:`run`, each episode played inside a process by a NumPy copy of the policy.

        ``params``: :func:`phirl.common.collector.policy_params` of an SB3 policy that
        :func:`phirl.common.collector.supports`; it acts deterministically (the Gaussian's mean,
        clipped), as ``predict(deterministic=True)`` does, in float32 like torch but not to the
        bit. No pipe round trip per step: a process gets a seed, sends back the episode's
        ``(return, ever succeeded)``. Each episode's numbers depend only on its seed and
        ``params``, not on the number of processes.
        """
        from multiprocessing.connection import wait

        if self.closed:
            raise RuntimeError("the episode pool is closed")
        results: list[tuple[float, bool] | None] = [None] * len(seeds)
        todo = iter(range(len(seeds)))
        busy: dict[Any, int] = {}  # remote -> index of the episode it plays
        owed: set[Any] = set()

        def start(remote: Any) -> None:
            index = next(todo, None)
            if index is not None:
                busy[remote] = index
                remote.send((f"{self._prefix}episode", (params, int(seeds[index]))))
                owed.add(remote)

        try:
            for remote in self.remotes:
                start(remote)
            finished = 0
            while busy:
                for remote in wait(list(busy)):
                    answer = _recv(remote)
                    owed.discard(remote)
                    results[busy.pop(remote)] = (float(answer[0]), bool(answer[1]))
                    finished += 1
                    if on_episode is not None:
                        on_episode(finished)
                    start(remote)
        finally:
            self._settle(owed)
        return [r for r in results if r is not None]

    def _settle(self, owed: set[Any]) -> None:
        """Read the answers still owed (a run stopped part-way), so the pipes stay in step."""
        for remote in owed:
            try:
                _recv(remote)
            except (EOFError, OSError):
                if self._prefix:
                    self._venv._broken = True  # a process died: close() terminates the rest
        owed.clear()

    def _play(
        self,
        policy: Callable[[np.ndarray], np.ndarray],
        busy: dict[Any, list[Any]],
        owed: set[Any],
        results: list[tuple[float, bool] | None],
        start: Callable[[Any], None],
        on_episode: Callable[[int], None] | None,
    ) -> None:
        from multiprocessing.connection import wait

        finished = 0
        while busy:
            for remote in wait(list(busy)):
                state = busy[remote]
                answer = _recv(remote)
                owed.discard(remote)
                if state[3]:  # the reset's first observation
                    state[3] = False
                    remote.send((f"{self._prefix}step", policy(answer)))
                    owed.add(remote)
                    continue
                obs, reward, terminated, truncated, success = answer
                state[1] += reward
                state[2] = state[2] or success
                if terminated or truncated:
                    results[state[0]] = (state[1], state[2])
                    del busy[remote]
                    finished += 1
                    if on_episode is not None:
                        on_episode(finished)
                    start(remote)
                else:
                    remote.send((f"{self._prefix}step", policy(obs)))
                    owed.add(remote)

    def close(self) -> None:
        """Close the envs and join the processes."""
        if self.closed:
            return
        if self._prefix:  # in a vec env's processes: drop the evaluation envs, keep the processes
            if self._venv._broken or self._venv.closed:
                self.closed = True
                return
            for remote in self.remotes:
                remote.send(("eval_close", None))
            for remote in self.remotes:
                _recv(remote)
            self.closed = True
            return
        _shut_down(self.remotes, self.processes)
        self.closed = True
