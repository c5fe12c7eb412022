"""Gymnasium tasks: the fast lift-like task, robosuite Lift and PickPlaceCan.

Every task is a gymnasium env id. Short aliases (``fastlift``, ``lift``, ``can``) map to registered
ids; any other registered id works wherever a task is asked for.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import gymnasium as gym
import numpy as np

FASTLIFT_ID = "phirl/FastLift-v0"
LIFT_ID = "phirl/Lift-v0"
CAN_ID = "phirl/PickPlaceCan-v0"

_ENTRY_POINTS = {
    FASTLIFT_ID: "phirl.tasks.fastlift:FastLiftEnv",
    LIFT_ID: "phirl.tasks.robosuite_tasks:LiftEnv",
    CAN_ID: "phirl.tasks.robosuite_tasks:PickPlaceCanEnv",
}
for _id, _entry in _ENTRY_POINTS.items():
    if _id not in gym.registry:
        gym.register(id=_id, entry_point=_entry, disable_env_checker=True)


@dataclass(frozen=True)
class TaskInfo:
    """What the library knows about a task beyond its gymnasium id."""

    env_id: str
    #: Privileged progress oracle (state vector -> 0..100), for simulated annotators.
    progress_from_state: Callable[[np.ndarray], float] | None = None
    #: The vec env that trains fastest: "dummy" for cheap envs, "subproc" (all cores) for physics.
    vec_env: str = "dummy"


def _fastlift_progress(state: np.ndarray) -> float:
    from phirl.tasks.fastlift import progress_from_state

    return progress_from_state(state)


TASKS: dict[str, TaskInfo] = {
    "fastlift": TaskInfo(FASTLIFT_ID, _fastlift_progress),
    "lift": TaskInfo(LIFT_ID, vec_env="subproc"),
    "can": TaskInfo(CAN_ID, vec_env="subproc"),
}


def resolve_task(task: str) -> TaskInfo:
    """Look a task up by alias or gymnasium id; unknown ids raise ``ValueError`` listing aliases."""
    if task in TASKS:
        return TASKS[task]
    for info in TASKS.values():
        if info.env_id == task:
            return info
    if task in gym.registry:
        return TaskInfo(task)
    raise ValueError(f"unknown task {task!r}: use one of {sorted(TASKS)} or a registered gymnasium env id")


def make_env(task: str, **kwargs: Any) -> gym.Env:
    """Create the env for a task alias or gymnasium id with keyword arguments."""
    return gym.make(resolve_task(task).env_id, **kwargs)
