"""PickPlace's staged reward and success check in compiled code, for the fast robosuite step.

robosuite's ``PickPlace.reward()`` (PickPlaceCan is PickPlace with one object in play) runs its
success check, which remembers which objects lie in their bins (``objects_in_bins``, state other
code reads), then four staged terms over the objects still out of their bins: reaching (distance
to the nearest), grasping (the contact list), lifting (height) and hovering (distance to the
target bin). In Python that is about a tenth of a PickPlaceCan step: name lookups, list
comprehensions and a dozen small numpy calls. :class:`PickPlaceKernel` computes the comparisons,
the contact check and the distances in one numba call per check over MuJoCo's arrays, and leaves
every ``tanh`` to numpy (numba's is the C library's, which differs from numpy's in the last bit).

The numbers are robosuite's: the same operations on the same values in the same order. A
distance is ``sqrt`` of ``np.dot(d, d)`` as ``np.linalg.norm`` computes it, with numba's
``np.dot`` (which calls BLAS, as numpy's does); :func:`dot_agrees` checks once per process that
the two give the same bits on this machine, and the kernel refuses to stand in otherwise. The
kernel's reward, success and ``objects_in_bins`` are also checked against robosuite's at
construction, and at every step of ``tests/phirl/tasks/test_fast_control.py``'s episodes. It
reads MuJoCo's arrays and writes none; ``objects_in_bins`` is written as robosuite writes it.
"""

from __future__ import annotations

import math
from typing import Any

import mujoco
import numpy as np
from numba import njit

from phirl.tasks.fast_task import _grasping

# robosuite's staged-reward multipliers (PickPlace.staged_rewards)
_REACH, _GRASP, _LIFT, _HOVER = 0.1, 0.35, 0.5, 0.7


@njit(cache=True)
def _dist(a: np.ndarray, b: np.ndarray) -> float:
    """``np.linalg.norm(a - b)`` as numpy computes it for a vector: ``sqrt(dot(d, d))``."""
    d = a - b
    return math.sqrt(np.dot(d, d))


@njit(cache=True)
def pickplace_in_bins(
    site_xpos: np.ndarray, xpos: np.ndarray, eef_site: int, bodies: np.ndarray, bounds: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """``_check_success``'s two readings per object: inside its bin's box, and the eef's distance.

    ``bounds[i]`` is robosuite's ``not_in_bin`` box for object ``i``: x low, x high, y low,
    y high, z low, z high (strict comparisons). The distance is only computed for an object in
    its box (robosuite's test is ``in box and reach < 0.6``; outside the box it cannot matter).
    """
    n = bodies.shape[0]
    inside = np.zeros(n, dtype=np.bool_)
    dist = np.zeros(n)
    for i in range(n):
        p = xpos[bodies[i]]
        b = bounds[i]
        if b[0] < p[0] < b[1] and b[2] < p[1] < b[3] and b[4] < p[2] < b[5]:
            inside[i] = True
            dist[i] = _dist(site_xpos[eef_site], p)
    return inside, dist


@njit(cache=True)
def pickplace_stage_terms(
    site_xpos: np.ndarray,
    xpos: np.ndarray,
    geoms: np.ndarray,
    grip_site: int,
    bodies: np.ndarray,
    active: np.ndarray,
    pads: np.ndarray,
    object_geoms: np.ndarray,
    z_target: float,
    placements: np.ndarray,
    half_x: float,
    half_y: float,
) -> tuple[float, bool, float, np.ndarray, np.ndarray]:
    """What ``staged_rewards`` reads, for the objects still out of their bins (``active``, non-empty).

    Returns the nearest active object's distance to the grip site, the grasp check against every
    active object's contact geoms, the smallest ``max(z_target - z, 0)``, and per active object its
    xy distance to its target placement and whether it is above its bin (``|dx| < half_x`` and
    ``|dy| < half_y``, robosuite's quarter bin sizes).
    """
    n = active.shape[0]
    target = np.zeros(object_geoms.shape[1], dtype=np.bool_)
    reach = np.inf
    z_min = np.inf
    hover = np.empty(n)
    above = np.empty(n, dtype=np.bool_)
    grip = site_xpos[grip_site]
    for k in range(n):
        i = active[k]
        p = xpos[bodies[i]]
        d = _dist(p, grip)
        if d < reach:
            reach = d
        z = max(z_target - p[2], 0.0)
        if z < z_min:
            z_min = z
        for g in range(target.shape[0]):
            if object_geoms[i, g]:
                target[g] = True
        # norm(placements[:, :2] - xy, axis=1): sqrt of the sum of the two squares, in that order
        dx = placements[i, 0] - p[0]
        dy = placements[i, 1] - p[1]
        hover[k] = math.sqrt(dx * dx + dy * dy)
        above[k] = abs(p[1] - placements[i, 1]) < half_y and abs(p[0] - placements[i, 0]) < half_x
    return reach, _grasping(geoms, pads, target), z_min, hover, above


#: :func:`dot_agrees`'s answer, once per process (it depends on the BLAS and the CPU).
_DOT_AGREES: bool | None = None


@njit(cache=True)
def _dists(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    out = np.empty(a.shape[0])
    for i in range(a.shape[0]):
        out[i] = _dist(a[i], b[i])
    return out


def dot_agrees(n: int = 2048) -> bool:
    """Whether the compiled distance gives ``np.linalg.norm``'s bits here (poses of a robot's scale)."""
    global _DOT_AGREES
    if _DOT_AGREES is None:
        rng = np.random.default_rng(20261224)
        a = rng.uniform(-1.5, 1.5, (n, 3))
        b = a + rng.normal(0.0, 1.0, (n, 3)) * rng.uniform(1e-4, 1.0, (n, 1))
        ours = _dists(a, b)
        _DOT_AGREES = all(ours[i] == np.linalg.norm(a[i] - b[i]) for i in range(n))
    return _DOT_AGREES


class PickPlaceKernel:
    """PickPlace's reward and success by the compiled functions above (module docstring).

    Built for one robosuite PickPlace env (PickPlaceCan and its siblings) and its current
    simulator; :meth:`matches` says whether it still fits. The observation stays the fast
    observer's (``observer``). Raises ValueError when the env is not one it can stand in for, or
    its numbers differ from robosuite's.
    """

    def __init__(self, env: Any, observer: Any) -> None:
        from robosuite.environments.base import MujocoEnv
        from robosuite.environments.manipulation.pick_place import PickPlace

        from phirl.tasks.fast_observe import FastChecks

        if not isinstance(env, PickPlace):
            raise ValueError(f"the PickPlace kernel does not compute {type(env).__name__}'s reward")
        for name in ("reward", "staged_rewards", "_check_success", "not_in_bin"):
            if getattr(type(env), name) is not getattr(PickPlace, name):
                raise ValueError(f"the env overrides robosuite's {name}")
        if type(env)._post_action is not MujocoEnv._post_action:
            raise ValueError("the env overrides robosuite's _post_action")
        if not dot_agrees():
            raise ValueError("numba's dot product rounds differently from numpy's on this machine")
        self.env = env
        self.observer = observer
        model, data = env.sim.model._model, env.sim.data._data
        self._model, self._data = model, data
        robot = env.robots[0]
        if set(robot.gripper) != {"right"} or list(robot.arms) != ["right"]:
            raise ValueError(f"grippers on arms {sorted(robot.gripper)}, not one on the right arm")
        gripper = robot.gripper["right"]
        self._eef_site = int(robot.eef_site_id["right"])
        self._grip_site = int(model.site(gripper.important_sites["grip_site"]).id)
        objects = list(env.objects)
        self._bodies = np.array([env.obj_body_id[obj.name] for obj in objects], dtype=np.int64)
        # robosuite's not_in_bin box per object, computed with its own arithmetic
        bounds = np.empty((len(objects), 6))
        for i in range(len(objects)):
            x_low, y_low = env.bin2_pos[0], env.bin2_pos[1]
            if i == 0 or i == 2:
                x_low -= env.bin_size[0] / 2
            if i < 2:
                y_low -= env.bin_size[1] / 2
            bounds[i] = (
                x_low,
                x_low + env.bin_size[0] / 2,
                y_low,
                y_low + env.bin_size[1] / 2,
                env.bin2_pos[2],
                env.bin2_pos[2] + 0.1,
            )
        self._bounds = bounds
        checks = getattr(env._check_grasp, "__self__", None)  # the ones the fast path installed
        if not isinstance(checks, FastChecks):
            checks = FastChecks(env)
        groups, _ = checks._grasp_groups(gripper, objects[0].contact_geoms)
        self._pads = np.stack(groups)
        self._object_geoms = np.stack([checks._geom_mask(obj.contact_geoms) for obj in objects])
        self._z_target = float(env.bin2_pos[2] + 0.25)
        bins = [env.object_to_id[obj.name.lower()] for obj in objects]
        self._placements = np.ascontiguousarray(env.target_bin_placements[bins, :2])
        self._half_x = float(env.bin_size[0] / 4.0)
        self._half_y = float(env.bin_size[1] / 4.0)
        self.obs = observer.observe()
        # robosuite's own reward, success and memory of the bins for the current state
        saved = np.array(env.objects_in_bins)
        reward = float(type(env).reward(env))
        theirs = np.array(env.objects_in_bins)
        env.objects_in_bins[:] = saved
        ours = self.reward()
        if ours != reward or not np.array_equal(env.objects_in_bins, theirs):
            raise ValueError(f"the compiled PickPlace reward {ours!r} differs from robosuite's {reward!r}")
        success = bool(type(env)._check_success(env))
        theirs = np.array(env.objects_in_bins)
        env.objects_in_bins[:] = saved
        ours_success = self.check_success()
        ours_bins = np.array(env.objects_in_bins)
        env.objects_in_bins[:] = saved  # the checks above leave the env as they found it
        if ours_success != success or not np.array_equal(ours_bins, theirs):
            raise ValueError("the compiled PickPlace success check differs from robosuite's")

    def matches(self, data: Any) -> bool:
        """Whether this kernel was built for the simulator data ``data``."""
        return data is self._data

    def check_success(self) -> bool:
        """The ``_check_success`` of robosuite: updates ``objects_in_bins``, returns the task's success."""
        env = self.env
        inside, dist = pickplace_in_bins(
            self._data.site_xpos, self._data.xpos, self._eef_site, self._bodies, self._bounds
        )
        in_bins = env.objects_in_bins
        for i in range(inside.shape[0]):
            in_bins[i] = int(bool(inside[i]) and (1 - np.tanh(10.0 * dist[i])) < 0.6)
        if env.single_object_mode in {1, 2}:
            return bool(np.sum(in_bins) > 0)
        return bool(np.sum(in_bins) == len(in_bins))

    def reward(self) -> float:
        """PickPlace's reward for the arrays as they are now (robosuite reads them right after the step)."""
        env = self.env
        data = self._data
        geoms = data.contact.geom
        if data.ncon and geoms.min() < 0:  # a flex contact has no geom: robosuite's own check
            return float(type(env).reward(env))
        self.check_success()
        in_bins = env.objects_in_bins
        reward = np.sum(in_bins)
        if env.reward_shaping:  # the env's settings as they are now, as robosuite reads them
            # robosuite's arithmetic, in its order (PickPlace.staged_rewards)
            active = np.flatnonzero(in_bins == 0)
            # with every object in its bin there is nothing to reach, grasp, lift or hover
            r_reach = r_grasp = r_lift = r_hover = 0.0
            if active.size:
                reach, grasped, z_min, hover, above = pickplace_stage_terms(
                    data.site_xpos,
                    data.xpos,
                    geoms,
                    self._grip_site,
                    self._bodies,
                    active,
                    self._pads,
                    self._object_geoms,
                    self._z_target,
                    self._placements,
                    self._half_x,
                    self._half_y,
                )
                r_reach = (1 - np.tanh(10.0 * reach)) * _REACH
                r_grasp = int(grasped) * _GRASP
                if r_grasp > 0.0:
                    r_lift = _GRASP + (1 - np.tanh(15.0 * z_min)) * (_LIFT - _GRASP)
                near = 1 - np.tanh(10.0 * hover)
                r_hover = np.max(
                    np.where(above, _LIFT + near * (_HOVER - _LIFT), r_lift + near * (_HOVER - _LIFT))
                )
            reward += max(r_reach, r_grasp, r_lift, r_hover)
        if env.reward_scale is not None:
            reward *= env.reward_scale
            if env.single_object_mode == 0:
                reward /= 4.0
        return float(reward)

    def after_physics(self) -> tuple[float, bool]:
        """Reward as robosuite computes it after a step, then kinematics, observation and success."""
        reward = self.reward()
        mujoco.mj_kinematics(self._model, self._data)
        self.obs = self.observer.observe()
        return reward, self.check_success()
