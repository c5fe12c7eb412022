"""Lift's reward, success and observation in compiled code, for the fast robosuite step.

After the physics of a fast step (:mod:`phirl.tasks.fast_control`), robosuite's Python still
computes Lift's reward (its ``reward()``: success height, gripper-to-cube distance, the grasp
check over the contact list) and the flat observation (the sensors' copies of site and body
poses), and the wrapper runs a full ``mj_forward`` so that the observation is a function of the
state. :class:`LiftKernel` does the reward and the observation with two numba calls reading
MuJoCo's arrays, and needs only ``mj_kinematics`` between them (every value the observation and
the success check read is a pose or a joint position); the rest of ``mj_forward`` (contacts,
constraint forces, velocities) is left to the env, which runs it before anything else reads the
simulator (:meth:`~phirl.tasks.robosuite_tasks.RobosuiteTaskEnv.sim`).

The numbers are robosuite's: the observation and success are copies and comparisons (equal to
the bit, checked at construction against :class:`~phirl.tasks.fast_observe.FastObserver`, which
is checked against robosuite's observables); the reward is robosuite's arithmetic in the same
order on the compiled checks, with numpy's ``norm`` and ``tanh``, so the same bits by
construction (checked at construction, and at every step of
``tests/phirl/tasks/test_fast_control.py``'s episodes). Dynamics are untouched: the kernel reads
MuJoCo's arrays and writes none.
"""

from __future__ import annotations

from typing import Any

import mujoco
import numpy as np
from numba import njit


@njit(cache=True)
def _grasping(geoms: np.ndarray, pads: np.ndarray, target: np.ndarray) -> bool:
    """The ``_check_grasp`` of robosuite: every pad group touches a target geom (contacts' geom pairs)."""
    for group in range(pads.shape[0]):
        touched = False
        for i in range(geoms.shape[0]):
            g1, g2 = geoms[i, 0], geoms[i, 1]
            if (pads[group, g1] and target[g2]) or (pads[group, g2] and target[g1]):
                touched = True
                break
        if not touched:
            return False
    return True


@njit(cache=True)
def lift_reward_terms(
    site_xpos: np.ndarray,
    xpos: np.ndarray,
    geoms: np.ndarray,
    grip_site: int,
    cube: int,
    pads: np.ndarray,
    cube_geoms: np.ndarray,
    success_z: float,
) -> tuple[bool, np.ndarray, bool]:
    """What robosuite Lift's ``reward()`` reads, from MuJoCo's arrays as they are after a step.

    Returns the success check, the cube's position minus the grip site's and the grasp check. The
    distance and the ``tanh`` stay numpy's (:meth:`LiftKernel.reward`): numba's ``tanh`` is the C
    library's, which differs from numpy's in the last bit, and its dot product calls another BLAS.
    """
    success = xpos[cube, 2] > success_z
    return success, xpos[cube] - site_xpos[grip_site], _grasping(geoms, pads, cube_geoms)


@njit(cache=True)
def lift_observe(
    site_xpos: np.ndarray,
    xpos: np.ndarray,
    xquat: np.ndarray,
    qpos: np.ndarray,
    eef_site: int,
    eef_body: int,
    cube: int,
    gripper_qpos: np.ndarray,
    success_z: float,
    out: np.ndarray,
) -> bool:
    """The flat observation into ``out`` (float32) and the success check, after ``mj_kinematics``.

    Layout (``POLICY_OBS_KEYS`` on Lift): eef position, eef body quaternion (x, y, z, w), gripper
    joint positions, cube position, cube quaternion (x, y, z, w), cube minus eef position.
    """
    k = 0
    for i in range(3):
        out[k] = site_xpos[eef_site, i]
        k += 1
    for i in (1, 2, 3, 0):
        out[k] = xquat[eef_body, i]
        k += 1
    for j in gripper_qpos:
        out[k] = qpos[j]
        k += 1
    for i in range(3):
        out[k] = xpos[cube, i]
        k += 1
    for i in (1, 2, 3, 0):
        out[k] = xquat[cube, i]
        k += 1
    for i in range(3):
        out[k] = xpos[cube, i] - site_xpos[eef_site, i]
        k += 1
    return xpos[cube, 2] > success_z


class LiftKernel:
    """Lift's reward, success and flat observation by the compiled functions above (module docstring).

    Built for one robosuite Lift env and its current simulator; :meth:`matches` says whether it
    still fits (robosuite rebuilds the sim when it loads another scene). Raises ValueError when
    the env is not one it can stand in for, or its numbers differ from robosuite's.
    """

    def __init__(self, env: Any, reference_obs: np.ndarray) -> None:
        from robosuite.environments.base import MujocoEnv
        from robosuite.utils.observables import NO_CORRUPTION, NO_FILTER

        from phirl.tasks.fast_observe import FastChecks

        if type(env).__name__ != "Lift":
            raise ValueError(f"the Lift kernel does not compute {type(env).__name__}'s reward")
        if type(env)._post_action is not MujocoEnv._post_action:
            raise ValueError("the env overrides robosuite's _post_action")
        for observable in env._observables.values():
            if observable._corrupter is not NO_CORRUPTION or observable._filter is not NO_FILTER:
                raise ValueError(f"observable {observable.name} has a corrupter or a filter")
        self.env = env
        model, data = env.sim.model._model, env.sim.data._data
        self._model, self._data = model, data
        robot = env.robots[0]
        if set(robot.gripper) != {"right"}:
            raise ValueError(f"grippers on arms {sorted(robot.gripper)}, not one on the right arm")
        gripper = robot.gripper["right"]
        self._eef_site = int(robot.eef_site_id["right"])
        self._grip_site = int(model.site(gripper.important_sites["grip_site"]).id)
        self._eef_body = int(model.body(robot.robot_model.eef_name["right"]).id)
        self._cube = int(env.cube_body_id)
        self._gripper_qpos = np.asarray(robot._ref_gripper_joint_pos_indexes["right"], dtype=np.int64)
        checks = getattr(env._check_grasp, "__self__", None)  # the ones the fast path installed
        if not isinstance(checks, FastChecks):
            checks = FastChecks(env)
        groups, cube_geoms = checks._grasp_groups(gripper, env.cube)
        self._pads = np.stack(groups)
        self._cube_geoms = cube_geoms
        self._success_z = float(env.model.mujoco_arena.table_offset[2]) + 0.04
        self._shaping = bool(env.reward_shaping)
        self._scaled = env.reward_scale is not None
        self._scale = float(env.reward_scale / 2.25) if self._scaled else 1.0
        self._views = (data.site_xpos, data.xpos, data.xquat, data.qpos)
        if reference_obs.shape != (19,):
            raise ValueError(f"a Lift observation of shape {reference_obs.shape}, not the default keys' 19")
        self.obs = np.empty(reference_obs.shape, dtype=np.float32)
        # robosuite's own reward and success for the current state, and the observation it gives
        reward = float(type(env).reward(env))
        ours = self.reward()
        if ours != reward:
            raise ValueError(f"the compiled Lift reward {ours!r} differs from robosuite's {reward!r}")
        success = self.observe()
        if not np.array_equal(self.obs, reference_obs):
            raise ValueError("the compiled Lift observation differs from robosuite's")
        if success != bool(type(env)._check_success(env)):
            raise ValueError("the compiled Lift success check differs from robosuite's")

    def matches(self, data: Any) -> bool:
        """Whether this kernel was built for the simulator data ``data``."""
        return data is self._data

    def reward(self) -> float:
        """Lift's reward for the arrays as they are now (robosuite reads them right after the step)."""
        site_xpos, xpos, _, _ = self._views
        data = self._data
        geoms = data.contact.geom
        if data.ncon and geoms.min() < 0:  # a flex contact has no geom: robosuite's own check
            return float(self.env.reward())
        success, diff, grasped = lift_reward_terms(
            site_xpos,
            xpos,
            geoms,
            self._grip_site,
            self._cube,
            self._pads,
            self._cube_geoms,
            self._success_z,
        )
        # robosuite's arithmetic, in its order (Lift.reward)
        reward = 0.0
        if success:
            reward = 2.25
        elif self._shaping:
            reward += 1 - np.tanh(10.0 * np.linalg.norm(diff))
            if grasped:
                reward += 0.25
        if self._scaled:
            reward *= self._scale
        return float(reward)

    def observe(self) -> bool:
        """Fill :attr:`obs` for the current kinematics; returns the success check."""
        site_xpos, xpos, xquat, qpos = self._views
        return lift_observe(
            site_xpos,
            xpos,
            xquat,
            qpos,
            self._eef_site,
            self._eef_body,
            self._cube,
            self._gripper_qpos,
            self._success_z,
            self.obs,
        )

    def after_physics(self) -> tuple[float, bool]:
        """Reward as robosuite computes it after a step, then kinematics, observation and success."""
        reward = self.reward()
        mujoco.mj_kinematics(self._model, self._data)
        return reward, self.observe()
