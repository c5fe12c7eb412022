"""Gymnasium envs for robosuite Lift and PickPlaceCan, set up as robomimic's datasets are.

Panda arm, ``OSC_POSE`` delta control (7-d action: 3 position, 3 rotation, 1 gripper; -1 opens),
20 Hz, dense shaped reward (``reward_shaping=True``: what evaluation reports), horizon 256 by
default (the paper's). An episode never terminates; it is *truncated* at the horizon (robosuite's
``GymWrapper`` reports that as ``terminated``, which would cut AIRL's shaping term wrongly).

Flat observation (the low-dim keys robomimic's policies use, concatenated in this order)::

    robot0_eef_pos (3), robot0_eef_quat (4), robot0_gripper_qpos (2), object (Lift 10, Can 14)

``object`` is robosuite's ``object-state``: Lift ``cube_pos, cube_quat, gripper_to_cube_pos``;
Can ``Can_pos, Can_quat, Can_to_robot0_eef_pos, Can_to_robot0_eef_quat``. :meth:`obs_dict` gives
every key robomimic stores (all ``robot0_*`` observables but ``proprio-state``, plus ``object``).

The simulator state (``states`` in robomimic files) is MuJoCo's flattened ``[time, qpos, qvel]``;
:meth:`reset_to` rebuilds the scene from a demo's ``model_file`` and replays such states.
robosuite is imported lazily: the rest of the library works without the ``sim`` extra.
"""

from __future__ import annotations

import copy
import logging
import os
import warnings
from typing import Any, ClassVar

import gymnasium as gym
import numpy as np
from gymnasium import spaces

# MuJoCo picks its GL backend when it is first imported; headless machines need EGL.
os.environ.setdefault("MUJOCO_GL", "egl")

#: robosuite env names of the tasks, by our alias.
ROBOSUITE_ENVS = {"lift": "Lift", "can": "PickPlaceCan"}
#: The keys of the flat observation, in order.
POLICY_OBS_KEYS: tuple[str, ...] = ("robot0_eef_pos", "robot0_eef_quat", "robot0_gripper_qpos", "object")
#: robosuite observables that depend on the last applied control (not on the simulator state), so
#: replaying states cannot reproduce them; they are not stored.
CONTROL_DEPENDENT_OBS = ("robot0_joint_acc",)

#: What robomimic's datasets pass to ``robosuite.make`` besides the controller (v1.4/v1.5 files).
DEFAULT_ENV_KWARGS: dict[str, Any] = {
    "robots": ["Panda"],
    "has_renderer": False,
    "has_offscreen_renderer": False,
    "ignore_done": True,
    "use_object_obs": True,
    "use_camera_obs": False,
    "control_freq": 20,
    "reward_shaping": True,
    "hard_reset": False,
}


class _OnceEach(logging.Filter):
    """Lets each distinct log message through once per process.

    robosuite warns about every controller part the robot lacks each time an env is built (about
    twenty identical lines per env); a training run builds many envs.
    """

    def __init__(self) -> None:
        super().__init__()
        self.seen: set[tuple[str, int, str]] = set()

    def filter(self, record: logging.LogRecord) -> bool:
        key = (record.pathname, record.lineno, record.getMessage())
        if key in self.seen:
            return False
        self.seen.add(key)
        return True


#: Installed on robosuite's logger by :func:`quiet_robosuite_repeats`.
ONCE_EACH = _OnceEach()


def quiet_robosuite_repeats() -> None:
    """Show each of robosuite's log messages once per process (idempotent)."""
    logger = logging.getLogger("robosuite_logs")
    if ONCE_EACH not in logger.filters:
        logger.addFilter(ONCE_EACH)


def default_controller_config() -> dict[str, Any]:
    """Robomimic's arm controller: ``OSC_POSE``, delta input, 5 cm / 0.5 rad per unit action."""
    from robosuite.controllers import load_composite_controller_config

    return load_composite_controller_config(controller="BASIC", robot="Panda")


def normalise_controller_config(config: dict[str, Any] | None, robots: Any) -> dict[str, Any]:
    """A robosuite 1.5 composite controller config from either layout.

    robomimic files written with robosuite <= 1.4 store a part config (``{"type": "OSC_POSE", ...}``);
    robosuite 1.5 wants a composite config with ``body_parts``. Both are accepted.
    """
    if config is None:
        return default_controller_config()
    from robosuite.controllers.composite.composite_controller_factory import (
        refactor_composite_controller_config,
    )

    robot = robots[0] if isinstance(robots, list | tuple) else robots
    return refactor_composite_controller_config(copy.deepcopy(config), robot, ["right"])


class SceneLoadError(RuntimeError):
    """robosuite could not build a scene from a demo's ``model_file``."""


def _reseed(rng: np.random.Generator, seed: int) -> None:
    # robosuite hands the same Generator object to its placement samplers and robots, so reseed it
    # in place instead of replacing it.
    rng.bit_generator.state = np.random.default_rng(seed).bit_generator.state


class RobosuiteTaskEnv(gym.Env):
    """A robosuite manipulation task as a gymnasium env (see the module docstring).

    ``env_kwargs`` go to ``robosuite.make`` on top of :data:`DEFAULT_ENV_KWARGS`; a robomimic
    file's ``env_args["env_kwargs"]`` can be passed as they are. ``render_camera`` /
    ``render_size`` enable ``render()`` (offscreen, ``MUJOCO_GL=egl`` when headless). ``fast``
    (default) steps through :mod:`phirl.tasks.fast_control` (the same torques, several times the
    speed); ``fast=False``, or a setting that path does not support (with a warning), runs
    robosuite's own ``env.step``. ``compiled=False`` keeps the fast path's physics but takes the
    policy substep's goal and gripper command, Lift's reward and observation from robosuite's
    Python again (:mod:`phirl.tasks.fast_goal`, :mod:`phirl.tasks.fast_task`: the same numbers;
    the switch is there to measure them).
    """

    metadata: ClassVar[dict[str, Any]] = {"render_modes": ["rgb_array"], "render_fps": 20}
    obs_keys = POLICY_OBS_KEYS

    def __init__(
        self,
        env_name: str = "Lift",
        horizon: int = 256,
        render_camera: str | None = None,
        render_size: int = 256,
        fast: bool = True,
        compiled: bool = True,
        **env_kwargs: Any,
    ) -> None:
        import robosuite

        quiet_robosuite_repeats()
        if env_name not in ROBOSUITE_ENVS.values():
            raise ValueError(
                f"unsupported robosuite env {env_name!r}: use one of {sorted(ROBOSUITE_ENVS.values())}"
            )
        self.env_name = env_name
        self.horizon = int(horizon)
        self.render_camera = render_camera
        self.render_size = int(render_size)
        kwargs = {**DEFAULT_ENV_KWARGS, **env_kwargs}
        for key in ("env_name", "env_version", "type"):
            kwargs.pop(key, None)
        kwargs["controller_configs"] = normalise_controller_config(
            kwargs.get("controller_configs"), kwargs["robots"]
        )
        # Flags this wrapper owns: episodes end only at our horizon; rendering is asked for here.
        kwargs.update(ignore_done=True, has_renderer=False, use_camera_obs=False, horizon=self.horizon)
        # Frames come from a mujoco.Renderer of our own (render_frame); robosuite's offscreen
        # context is not needed.
        kwargs["has_offscreen_renderer"] = False
        self._renderer: Any = None
        self._renderer_key: tuple[int, int] | None = None
        self._scene_option: Any = None
        # robosuite draws the scene (Lift's cube size, for one) from its own RNG when it builds the
        # model; a fixed seed makes every instance build the same scene, so demos and evaluation
        # episodes depend on reset seeds only.
        kwargs.setdefault("seed", 0)
        self.env_kwargs = kwargs
        self.render_mode = "rgb_array" if render_camera is not None else None
        self._env = robosuite.make(env_name, **kwargs)
        # robosuite compiles the robot's MJCF on its own once, to read its dimensions, and keeps
        # that model (tens of MB of meshes per env) though nothing reads it afterwards.
        for robot in self._env.robots:
            robot.robot_model.mujoco_model = None
        # robomimic activates these observables when it records datasets; we store them too.
        for name in self._env.observation_names:
            if "joint_pos" in name or "eef_vel" in name:
                self._env.modify_observable(observable_name=name, attribute="active", modifier=True)
        import mujoco

        self._kinematics = mujoco.mj_kinematics
        self._fast: Any = None
        self._compiled = bool(compiled)
        #: Whether the observation reads poses and joint positions only (the default keys: checked
        #: to the bit in the tests), so that kinematics alone can stand for the forward pass.
        self._poses_only = self._compiled and tuple(self.obs_keys) == POLICY_OBS_KEYS
        self._kernel: Any = None
        self._forward_due = False
        if fast:
            from phirl.tasks.fast_control import FastOSCStepper, unsupported

            reason = unsupported(self._env)
            if reason is None:
                self._fast = FastOSCStepper(self._env, compiled_goal=compiled)
            else:
                warnings.warn(
                    f"the fast control path does not support this env ({reason}); using robosuite's step",
                    stacklevel=2,
                )
        self._t = 0
        self._env.reset()
        self._fast_obs: Any = None
        self._fast_obs_data: Any = None
        obs = self._flat_obs()
        self._current_xml = self._own_xml = self.model_xml()
        low, high = self._env.action_spec
        self.action_space = spaces.Box(low.astype(np.float32), high.astype(np.float32), dtype=np.float32)
        self.observation_space = spaces.Box(-np.inf, np.inf, shape=obs.shape, dtype=np.float32)

    # -- robomimic-facing helpers -----------------------------------------------------------------
    @property
    def sim(self) -> Any:
        """The MuJoCo simulation (robosuite's ``MjSim``), every derived quantity up to date."""
        self._settle()
        return self._env.sim

    @property
    def robosuite_env(self) -> Any:
        """The wrapped robosuite env (for privileged checks: grasp, success, target bins)."""
        self._settle()
        return self._env

    def _settle(self) -> None:
        """Run the full ``mj_forward`` a compiled step left out (it computed kinematics only).

        After a fast step (Lift's :class:`~phirl.tasks.fast_task.LiftKernel`, or any task's
        kinematics-only pass for the default observation), MuJoCo's contacts, velocities and
        forces are still those of the last physics substep; everything that may read them (the
        ``sim`` and ``robosuite_env`` properties, grasp checks, robomimic's observations,
        rendering, the success check) calls this first, so they see what a full forward gives.
        Code that keeps a reference to ``sim`` across steps bypasses it: take it afresh.
        """
        if self._forward_due:
            self._forward_due = False
            self._env.sim.forward()

    def env_args(self) -> dict[str, Any]:
        """Robomimic's ``env_args``: env name, version, type 1 and the kwargs to rebuild this env."""
        import robosuite

        return {
            "env_name": self.env_name,
            "env_version": robosuite.__version__,
            "type": 1,
            "env_kwargs": copy.deepcopy(self.env_kwargs),
        }

    def get_state(self) -> np.ndarray:
        """MuJoCo's flattened state ``[time, qpos, qvel]`` (robomimic's ``states`` row)."""
        return np.array(self._env.sim.get_state().flatten())

    def model_xml(self) -> str:
        """The current scene's MJCF (robomimic's ``model_file`` demo attr)."""
        return str(self._env.sim.model.get_xml())

    def set_state(self, state: np.ndarray) -> np.ndarray:
        """Set the simulator state, recompute kinematics; returns the flat observation."""
        self.set_sim_state(state)
        return self._flat_obs()

    def reset_to(self, state: np.ndarray, model_xml: str | None = None) -> np.ndarray:
        """Rebuild the scene from ``model_xml`` (if given) and set ``state``, as robomimic replays."""
        # Rebuilding the sim costs ~0.5 s; demos recorded in this very scene skip it.
        if model_xml and model_xml != self._current_xml:
            try:
                self._load_xml(model_xml)
            except Exception as exc:
                # robosuite fails in assorted ways (missing names, bad assets) on a scene another
                # version wrote; leave the env usable in its own scene and say so.
                self._load_xml(self._own_xml)
                raise SceneLoadError(str(exc) or type(exc).__name__) from exc
        self._t = 0
        return self.set_state(state)

    def restore_own_scene(self, state: np.ndarray) -> np.ndarray:
        """Go back to the scene this env built itself and set ``state`` in it."""
        if self._current_xml != self._own_xml:
            self._load_xml(self._own_xml)
        self._t = 0
        return self.set_state(state)

    def _load_xml(self, xml: str) -> None:
        self._forward_due = False
        self._env.reset_from_xml_string(self._env.edit_model_xml(xml))
        self._env.sim.reset()
        self._current_xml = xml

    def obs_dict(self) -> dict[str, np.ndarray]:
        """Every observation robomimic stores, for the current simulator state."""
        raw = self._observe()
        out = {"object": np.array(raw["object-state"], dtype=np.float64)}
        for key, value in raw.items():
            if (
                key.startswith("robot0_")
                and not key.endswith("proprio-state")
                and key not in CONTROL_DEPENDENT_OBS
            ):
                out[key] = np.array(value, dtype=np.float64)
        return out

    def is_success(self) -> bool:
        """The task's own success check."""
        self._settle()
        return bool(self._env._check_success())

    # -- privileged task state (operators and the progress oracle) ---------------------------------
    def eef_pos(self) -> np.ndarray:
        """Position of the gripper's grip site (between the fingertips)."""
        robot = self._env.robots[0]
        return np.array(self.sim.data.site_xpos[robot.eef_site_id["right"]])

    def object_pos(self) -> np.ndarray:
        """Centre of the object to be manipulated."""
        raise NotImplementedError

    def is_grasping(self) -> bool:
        """Whether both fingers hold the object (robosuite's own grasp check)."""
        raise NotImplementedError

    def progress(self) -> float:
        """Privileged task progress 0-100 of the current simulator state, by stages."""
        raise NotImplementedError

    def progress_of_state(self, state: np.ndarray) -> float:
        """Progress of a given simulator state (sets it; for annotating replayed demos)."""
        self.set_sim_state(state)
        return self.progress()

    #: Forced observable passes per observation. robosuite's sensors read each other's values from
    #: an observation cache, and some read a value computed *later* in the same pass (PickPlaceCan's
    #: ``Can_to_robot0_eef_*`` come before ``Can_pos``), so one pass mixes in the previous pass's
    #: values; a second makes the observation a function of the state alone.
    obs_passes: int = 2

    def _observe(self) -> dict[str, Any]:
        """All observables of the current simulator state (``obs_passes`` forced passes)."""
        self._settle()
        raw: dict[str, Any] = {}
        for _ in range(self.obs_passes):
            raw = self._env._get_observations(force_update=True)
        return raw

    def _flat_obs(self) -> np.ndarray:
        """The flat observation of the current state, robosuite's numbers.

        On the fast path it comes from only the sensors it needs
        (:class:`~phirl.tasks.fast_observe.FastObserver`); otherwise from robosuite's observables.
        """
        if self._fast is None:
            return self._flat(self._observe())
        data = self._env.sim.data._data
        if self._fast_obs_data is not data:  # robosuite rebuilt the sim (a scene from a file)
            from phirl.tasks.fast_observe import FastChecks, FastObserver

            if not isinstance(getattr(self._env._check_grasp, "__self__", None), FastChecks):
                FastChecks(self._env).install()  # once: it follows rebuilt sims itself
            try:
                self._fast_obs = FastObserver(self._env, self.obs_keys)
            except ValueError as exc:
                warnings.warn(f"robosuite's observables instead of the fast observation: {exc}", stacklevel=2)
                self._fast_obs = None
            self._fast_obs_data = data
            self._kernel = self._task_kernel()
        if self._fast_obs is None:
            return self._flat(self._observe())
        return self._fast_obs.observe()

    def _task_kernel(self) -> Any:
        """The compiled reward and success for this task's sim, or None.

        Lift: :mod:`phirl.tasks.fast_task`; PickPlaceCan: :mod:`phirl.tasks.fast_pickplace`.
        """
        if not self._poses_only or self._fast_obs is None or self.env_name not in ("Lift", "PickPlaceCan"):
            return None
        try:
            if self.env_name == "Lift":
                from phirl.tasks.fast_task import LiftKernel

                return LiftKernel(self._env, self._fast_obs.observe())
            from phirl.tasks.fast_pickplace import PickPlaceKernel

            return PickPlaceKernel(self._env, self._fast_obs)
        except ValueError as exc:
            warnings.warn(
                f"robosuite's reward and observation instead of the compiled ones: {exc}", stacklevel=2
            )
            return None

    def _flat(self, raw: dict[str, Any]) -> np.ndarray:
        parts = [raw["object-state"] if k == "object" else raw[k] for k in self.obs_keys]
        return np.concatenate([np.ravel(p) for p in parts]).astype(np.float32)

    # -- gymnasium API ----------------------------------------------------------------------------
    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        """Reset; with ``seed`` the object placement and robot start are reproducible."""
        super().reset(seed=seed)
        if seed is not None:
            _reseed(self._env.rng, seed)
        self._forward_due = False
        self._t = 0
        self._env.reset()
        obs = self._flat_obs()
        return obs, {"is_success": self.is_success()}

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        """One 20 Hz control step; ``truncated`` at the horizon, never ``terminated``."""
        action = np.clip(np.asarray(action, dtype=np.float64), self.action_space.low, self.action_space.high)
        kernel = self._kernel
        if kernel is not None and kernel.matches(self._env.sim.data._data):
            # The compiled path: physics, then reward, kinematics, observation and success in
            # compiled code; the rest of the forward pass waits until something reads the sim.
            env = self._env
            self._fast.step_physics(action)
            reward, success = kernel.after_physics()
            env.done = (env.timestep >= env.horizon) and not env.ignore_done
            self._forward_due = True
            self._t += 1
            return kernel.obs.copy(), float(reward), False, self._t >= self.horizon, {"is_success": success}
        # No settle first: the physics' mj_step1 recomputes everything a pending forward would.
        if self._fast is not None:
            reward, _done, info = self._fast.step(action)
        else:
            _raw, reward, _done, info = self._env.step(action)
        info = dict(info)
        # robosuite reads observations right after the last physics substep, when MuJoCo's derived
        # quantities (site positions) still lag qpos by one substep. One forward pass makes the
        # observation a function of the state, so replaying ``states`` reproduces it exactly.
        data = self._env.sim.data._data
        if self._poses_only and self._fast_obs is not None and self._fast_obs_data is data:
            # The fast observer's sensors and the success check read poses only: kinematics is
            # enough for them, the rest of the forward pass waits until something reads the sim.
            self._kinematics(self._env.sim.model._model, data)
            self._forward_due = True
            obs = self._fast_obs.observe()
            info["is_success"] = bool(self._env._check_success())
        else:
            self._env.sim.forward()
            obs = self._flat_obs()
            info["is_success"] = self.is_success()
        self._t += 1
        return obs, float(reward), False, self._t >= self.horizon, info

    def render(self) -> np.ndarray | None:  # type: ignore[override]
        """An RGB frame from ``render_camera`` (``render_size`` square), upright."""
        if self.render_camera is None:
            return None
        return self.render_frame(self.render_camera, self.render_size)

    def render_frame(self, camera: str, size: int) -> np.ndarray:
        """An upright ``size x size`` RGB frame of the current state from a named camera."""
        import mujoco

        model = self._env.sim.model._model
        key = (id(model), size)
        if self._renderer is None or self._renderer_key != key:
            if self._renderer is not None:
                self._renderer.close()
            self._renderer = mujoco.Renderer(model, height=size, width=size)
            self._renderer_key = key
            # As robosuite renders: visual meshes (group 1) only, collision geoms (group 0) hidden.
            self._scene_option = mujoco.MjvOption()
            self._scene_option.geomgroup[0] = 0
        self._settle()
        self._renderer.update_scene(self._env.sim.data._data, camera=camera, scene_option=self._scene_option)
        return self._renderer.render()

    def set_sim_state(self, state: np.ndarray) -> None:
        """Set the simulator state and recompute kinematics only (no observations; for rendering)."""
        self._env.sim.set_state_from_flattened(np.asarray(state, dtype=np.float64))
        self._env.sim.forward()
        self._forward_due = False

    def close(self) -> None:
        """Free the simulation and any renderer."""
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None
        self._env.close()


def _reach_fraction(d: float) -> float:
    return 1.0 - min(d, REACH_RANGE) / REACH_RANGE


#: Distance (metres) from which reaching progress starts to count.
REACH_RANGE = 0.3


class LiftEnv(RobosuiteTaskEnv):
    """robosuite Lift (Panda, OSC_POSE, 20 Hz, shaped reward, horizon 256).

    Progress stages: reach 0-40 (gripper-to-cube distance from 30 cm to 0), grasp 60, lift 60-100
    (held cube raised to the success height, 4 cm above the table); 100 whenever the cube is above
    that height.
    """

    #: Lift's observables come producers first, so one pass gives the state's observation (tested).
    obs_passes = 1

    #: Lift's success height above the table top (robosuite's check).
    LIFT_HEIGHT = 0.04

    def __init__(self, **kwargs: Any) -> None:
        kwargs.pop("env_name", None)
        super().__init__(env_name="Lift", **kwargs)

    def table_height(self) -> float:
        """Height of the table top."""
        return float(self._env.model.mujoco_arena.table_offset[2])

    def object_pos(self) -> np.ndarray:
        """Cube centre."""
        return np.array(self.sim.data.body_xpos[self._env.cube_body_id])

    def is_grasping(self) -> bool:
        """Whether the gripper holds the cube."""
        self._settle()
        return bool(self._env._check_grasp(gripper=self._env.robots[0].gripper, object_geoms=self._env.cube))

    def progress(self) -> float:
        """Reach 0-40, grasp 60, lift to 100 (see the class docstring)."""
        cube = self.object_pos()
        rest = self.table_height() + self._env.cube.top_offset[2]
        if cube[2] > self.table_height() + self.LIFT_HEIGHT:
            return 100.0
        if self.is_grasping():
            frac = np.clip((cube[2] - rest) / (self.table_height() + self.LIFT_HEIGHT - rest), 0.0, 1.0)
            return float(60.0 + 40.0 * frac)
        return float(40.0 * _reach_fraction(float(np.linalg.norm(cube - self.eef_pos()))))


class PickPlaceCanEnv(RobosuiteTaskEnv):
    """robosuite PickPlaceCan (Panda, OSC_POSE, 20 Hz, shaped reward, horizon 256).

    Progress stages: reach 0-20, grasp 30, lift 30-50 (held can raised to the carry height, 25 cm
    above the target bin, robosuite's lift target), hover 50-80 (carried over its target spot),
    place 80-100 (lowered into the target bin; 100 once robosuite's success check holds).
    """

    #: Carry height above the target bin (robosuite's staged reward lifts to bin2 + 0.25).
    CARRY_HEIGHT = 0.25

    def __init__(self, **kwargs: Any) -> None:
        kwargs.pop("env_name", None)
        super().__init__(env_name="PickPlaceCan", **kwargs)
        self._rest_z = float(self.object_pos()[2])

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        """Reset and remember where the can rests."""
        out = super().reset(seed=seed, options=options)
        self._rest_z = float(self.object_pos()[2])
        return out

    def _obj(self) -> Any:
        return self._env.objects[self._env.object_id]

    def object_pos(self) -> np.ndarray:
        """Can centre."""
        return np.array(self.sim.data.body_xpos[self._env.obj_body_id[self._obj().name]])

    def target_pos(self) -> np.ndarray:
        """Where the can belongs: its spot in the target bin (x, y, bin floor z)."""
        return np.array(self._env.target_bin_placements[self._env.object_id])

    def bin_floor(self) -> float:
        """Height of the target bin's floor."""
        return float(self._env.bin2_pos[2])

    def is_grasping(self) -> bool:
        """Whether the gripper holds the can."""
        self._settle()
        return bool(
            self._env._check_grasp(
                gripper=self._env.robots[0].gripper, object_geoms=self._obj().contact_geoms
            )
        )

    def in_target_bin(self) -> bool:
        """Whether the can's centre is inside its target bin section."""
        return not bool(self._env.not_in_bin(self.object_pos(), self._env.object_id))

    def progress(self) -> float:
        """Reach, grasp, lift, hover, place (see the class docstring)."""
        if self.is_success():
            return 100.0
        can, target = self.object_pos(), self.target_pos()
        carry_z = self.bin_floor() + self.CARRY_HEIGHT
        dxy = float(np.linalg.norm(can[:2] - target[:2]))
        if self.in_target_bin():
            # In the bin but not yet released (or the gripper is still too close).
            return 90.0
        if not self.is_grasping():
            return float(20.0 * _reach_fraction(float(np.linalg.norm(can - self.eef_pos()))))
        lift = float(np.clip((can[2] - self._rest_z) / max(carry_z - self._rest_z, 1e-6), 0.0, 1.0))
        hover = 1.0 - min(dxy, HOVER_RANGE) / HOVER_RANGE
        if hover > 0.8 and lift > 0.5:
            low = float(np.clip((carry_z - can[2]) / (carry_z - self.bin_floor() - 0.05), 0.0, 1.0))
            return float(80.0 + 10.0 * low)
        return float(30.0 + 20.0 * lift + 30.0 * hover * lift)


#: Horizontal distance over which hover progress counts (bin 1 to the target spot is ~40 cm).
HOVER_RANGE = 0.4


#: The env class of each supported robosuite env name.
ENV_CLASSES: dict[str, type[RobosuiteTaskEnv]] = {"Lift": LiftEnv, "PickPlaceCan": PickPlaceCanEnv}
