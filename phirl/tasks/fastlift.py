"""FastLift: a numpy-only stand-in for robosuite Lift, fast enough for CI learning tests.

It keeps Lift's structure: a parallel-jaw gripper (position-controlled end effector, like robosuite's
OSC_POSE arm without rotation) must reach a cube on a table, close on it and lift its centre above
``success_height``. A cube that is released falls back to the table. Observations follow robomimic's
low-dim key names so the same HDF5 layout, loaders and reward nets serve both.

State vector (what ``get_state`` returns and the HDF5 ``states`` dataset stores)::

    [eef_x, eef_y, eef_z, aperture, cube_x, cube_y, cube_z, cube_vz, grasped, off_x, off_y, off_z, t]

``aperture`` is 1 for fully open fingers and 0 for closed; while the cube is held the fingers stop at
``CUBE_APERTURE`` (the cube's width), which is how a policy can tell a grasp from an empty close.

Reward: robosuite Lift's shaped reward (reach ``1 - tanh(10 d)`` plus 0.25 while grasping, 2.25 on
success), scaled by 1/2.25 so one step pays at most 1. By default the episode never terminates; it
is truncated at ``horizon``, as robomimic's Lift (``ignore_done``) is. With ``terminate_on_success``
it terminates on the first successful step instead (see the constructor).
"""

from __future__ import annotations

import math
from typing import Any, ClassVar

import gymnasium as gym
import numpy as np
from gymnasium import spaces

#: Control period: 20 Hz, as robomimic's robosuite tasks.
DT = 0.05
#: Largest end-effector displacement per step for an action component of 1 (metres).
MAX_STEP = 0.02
#: Aperture change per step when closing (2 steps from open to closed) and when opening (4 steps).
CLOSE_RATE = 0.5
OPEN_RATE = 0.25
#: Cube half size (metres); the cube's centre rests at this height on the table.
CUBE_HALF = 0.02
#: Aperture at which the fingers touch a 4 cm cube (open fingers span 8 cm).
CUBE_APERTURE = 0.5
#: A held cube slips out once the fingers open past this (friction holds it until then).
RELEASE_APERTURE = 0.75
#: Horizontal and vertical tolerance between the finger centre and the cube centre for a grasp.
GRASP_TOL_XY = 0.02
GRASP_TOL_Z = 0.02
#: Cube centre height above which the task counts as solved (robosuite: table + 0.04).
SUCCESS_HEIGHT = 0.04
GRAVITY = 9.81
WORKSPACE_LOW = (-0.3, -0.3, 0.01)
WORKSPACE_HIGH = (0.3, 0.3, 0.4)

STATE_DIM = 13
OBS_KEYS: tuple[str, ...] = ("robot0_eef_pos", "robot0_gripper_qpos", "cube_pos", "gripper_to_cube_pos")
OBS_KEY_DIMS: dict[str, int] = {
    "robot0_eef_pos": 3,
    "robot0_gripper_qpos": 2,
    "cube_pos": 3,
    "gripper_to_cube_pos": 3,
}
OBS_DIM = sum(OBS_KEY_DIMS.values())

#: Progress stages of the oracle, as fractions of 100: reaching earns up to REACH, a grasp jumps to
#: GRASP, lifting the held cube to the success height fills the rest.
PROGRESS_REACH = 40.0
PROGRESS_GRASP = 60.0
#: Distance from which reaching progress starts to count.
PROGRESS_REACH_RANGE = 0.3


def _clip(x: float, lo: float, hi: float) -> float:
    return lo if x < lo else hi if x > hi else x


def progress_from_state(state: np.ndarray) -> float:
    """Privileged progress oracle (0-100) by stages: reach, grasp, lift.

    Reaching: ``40 * (1 - d / 0.3)`` for the finger-to-cube distance ``d`` (clipped at 0), grasped:
    60 plus up to 40 for lifting the held cube from the table to the success height; 100 once the
    cube's centre is above the success height, held or falling.
    """
    ex, ey, ez, _ap, cx, cy, cz, _vz, grasped = (float(v) for v in state[:9])
    if cz > SUCCESS_HEIGHT:
        return 100.0
    if grasped > 0.5:
        lift = _clip((cz - CUBE_HALF) / (SUCCESS_HEIGHT - CUBE_HALF), 0.0, 1.0)
        return PROGRESS_GRASP + (100.0 - PROGRESS_GRASP) * lift
    d = math.sqrt((ex - cx) ** 2 + (ey - cy) ** 2 + (ez - cz) ** 2)
    return PROGRESS_REACH * _clip(1.0 - d / PROGRESS_REACH_RANGE, 0.0, 1.0)


def obs_from_state(state: np.ndarray) -> np.ndarray:
    """Flat observation (``OBS_KEYS`` concatenated, float32) for a state vector."""
    ex, ey, ez, ap, cx, cy, cz = (float(v) for v in state[:7])
    half = 0.04 * ap
    return np.array(
        [ex, ey, ez, half, -half, cx, cy, cz, cx - ex, cy - ey, cz - ez],
        dtype=np.float32,
    )


def split_obs(flat: np.ndarray) -> dict[str, np.ndarray]:
    """Split flat observations (``(..., OBS_DIM)``) into robomimic-style keyed arrays."""
    out: dict[str, np.ndarray] = {}
    i = 0
    for key in OBS_KEYS:
        n = OBS_KEY_DIMS[key]
        out[key] = flat[..., i : i + n]
        i += n
    return out


class FastLiftEnv(gym.Env):
    """Reach a cube, grasp it and lift it; numpy only, >= 20,000 steps/s on one core.

    Actions are 4-d in [-1, 1]: end-effector displacement (x, y, z, scaled by ``MAX_STEP``) and a
    gripper command (> 0 closes, <= 0 opens), the same convention as robosuite's OSC_POSE + gripper.
    """

    metadata: ClassVar[dict[str, Any]] = {"render_modes": [], "render_fps": int(1 / DT)}
    obs_keys = OBS_KEYS

    def __init__(
        self,
        horizon: int = 100,
        cube_range: float = 0.03,
        reward_shaping: bool = True,
        terminate_on_success: bool = False,
    ) -> None:
        """Create the env.

        Args:
            horizon: steps before the episode is truncated (robomimic Lift uses 256 in the paper).
            cube_range: the cube's initial x and y are uniform in ``[-cube_range, cube_range]``.
            reward_shaping: dense robosuite-style reward when True, sparse success reward otherwise.
            terminate_on_success: end the episode (``terminated``) on the first successful step, as
                robomimic's data collection stopped its demos; off by default (robomimic's Lift
                training env ignores ``done`` and only truncates).
        """
        super().__init__()
        self.horizon = int(horizon)
        self.cube_range = float(cube_range)
        self.reward_shaping = bool(reward_shaping)
        self.terminate_on_success = bool(terminate_on_success)
        self.action_space = spaces.Box(-1.0, 1.0, shape=(4,), dtype=np.float32)
        self.observation_space = spaces.Box(-np.inf, np.inf, shape=(OBS_DIM,), dtype=np.float32)
        self._s = [0.0] * STATE_DIM

    # -- state access (replay, operators, oracles) ------------------------------------------------
    def get_state(self) -> np.ndarray:
        """The full simulator state as a float64 vector (see the module docstring)."""
        return np.array(self._s, dtype=np.float64)

    def set_state(self, state: np.ndarray) -> np.ndarray:
        """Restore a state from ``get_state`` and return its observation."""
        if len(state) != STATE_DIM:
            raise ValueError(f"FastLift state has {STATE_DIM} entries, got {len(state)}")
        self._s = [float(v) for v in state]
        return obs_from_state(state)

    def set_sim_state(self, state: np.ndarray) -> None:
        """Restore a state without computing an observation (the renderer's interface)."""
        self.set_state(state)

    def render_frame(self, camera: str = "side", size: int = 256) -> np.ndarray:
        """The current state drawn by :func:`render_state`.

        ``camera`` is accepted for the renderer's interface; FastLift has one view.
        """
        return render_state(np.asarray(self._s), size)

    def progress(self) -> float:
        """Oracle progress (0-100) of the current state."""
        return progress_from_state(np.asarray(self._s))

    def is_success(self) -> bool:
        """The env's own success check: the cube's centre above ``SUCCESS_HEIGHT``."""
        return self._s[6] > SUCCESS_HEIGHT

    # -- gymnasium API ------------------------------------------------------------------------------
    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        """Reset; the same seed gives the same initial state."""
        super().reset(seed=seed)
        rng = self.np_random
        r = self.cube_range
        cx, cy = (float(v) for v in rng.uniform(-r, r, size=2))
        # As in robosuite Lift: the gripper starts about 10 cm above and a little behind the cube.
        ex, ey = (float(v) for v in rng.uniform(-0.02, 0.02, size=2))
        ex -= 0.05
        ez = 0.12 + float(rng.uniform(-0.01, 0.01))
        self._s = [ex, ey, ez, 1.0, cx, cy, CUBE_HALF, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]
        return obs_from_state(self._s), {"is_success": False}  # type: ignore[arg-type]

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        """Advance one control step (``DT`` seconds)."""
        a0, a1, a2, a3 = (float(v) for v in action)
        s = self._s
        ex, ey, ez, ap, cx, cy, cz, vz, grasped, ox, oy, oz, t = s
        lo, hi = WORKSPACE_LOW, WORKSPACE_HIGH
        ex = _clip(ex + MAX_STEP * _clip(a0, -1.0, 1.0), lo[0], hi[0])
        ey = _clip(ey + MAX_STEP * _clip(a1, -1.0, 1.0), lo[1], hi[1])
        ez = _clip(ez + MAX_STEP * _clip(a2, -1.0, 1.0), lo[2], hi[2])

        if a3 > 0.0:  # close
            new_ap = max(0.0, ap - CLOSE_RATE)
            if (
                grasped < 0.5
                and ap > CUBE_APERTURE
                and new_ap <= CUBE_APERTURE
                and abs(ex - cx) < GRASP_TOL_XY
                and abs(ey - cy) < GRASP_TOL_XY
                and abs(ez - cz) < GRASP_TOL_Z
            ):
                grasped = 1.0
                ox, oy, oz = cx - ex, cy - ey, cz - ez
            if grasped > 0.5:
                new_ap = max(new_ap, CUBE_APERTURE)
            ap = new_ap
        else:  # open
            ap = min(1.0, ap + OPEN_RATE)
            if grasped > 0.5 and ap >= RELEASE_APERTURE:
                grasped = 0.0
                vz = 0.0

        if grasped > 0.5:
            cx, cy = ex + ox, ey + oy
            cz = max(CUBE_HALF, ez + oz)
            vz = 0.0
        elif cz > CUBE_HALF:
            vz -= GRAVITY * DT
            cz += vz * DT
            if cz <= CUBE_HALF:
                cz, vz = CUBE_HALF, 0.0

        t += 1.0
        self._s = [ex, ey, ez, ap, cx, cy, cz, vz, grasped, ox, oy, oz, t]
        success = cz > SUCCESS_HEIGHT
        if self.reward_shaping:
            if success:
                reward = 1.0
            else:
                d = math.sqrt((ex - cx) ** 2 + (ey - cy) ** 2 + (ez - cz) ** 2)
                reward = (1.0 - math.tanh(10.0 * d) + (0.25 if grasped > 0.5 else 0.0)) / 2.25
        else:
            reward = 1.0 if success else 0.0
        half = 0.04 * ap
        obs = np.array([ex, ey, ez, half, -half, cx, cy, cz, cx - ex, cy - ey, cz - ez], dtype=np.float32)
        truncated = t >= self.horizon
        terminated = success and self.terminate_on_success
        return obs, reward, terminated, truncated, {"is_success": success, "grasped": grasped > 0.5}


#: What the side camera shows (metres): x across, z up; the table top is z = 0.
_VIEW_X = (-0.16, 0.16)
_VIEW_Z = (-0.03, 0.22)


def render_state(state: np.ndarray, size: int = 256) -> np.ndarray:
    """A side view (x across, z up) of a state as an ``(size, size, 3)`` uint8 image.

    Drawn with numpy, no GL: the table, the cube (red; green once above the success height),
    the two fingers at the current aperture and the wrist above them, and in the top-right corner
    a small top view (x, y) of gripper and cube. Enough to judge reach, grasp and lift by eye.
    """
    ex, ey, ez, ap, cx, cy, cz = (float(v) for v in state[:7])
    img = np.empty((size, size, 3), dtype=np.uint8)
    img[:] = np.linspace(236, 200, size, dtype=np.float32)[:, None, None].astype(np.uint8)

    def px(x: float, z: float) -> tuple[int, int]:
        u = (x - _VIEW_X[0]) / (_VIEW_X[1] - _VIEW_X[0]) * size
        v = (1.0 - (z - _VIEW_Z[0]) / (_VIEW_Z[1] - _VIEW_Z[0])) * size
        return round(u), round(v)

    def box(x0: float, z0: float, x1: float, z1: float, color: tuple[int, int, int]) -> None:
        (u0, v1), (u1, v0) = px(x0, z0), px(x1, z1)
        u0, u1 = max(0, min(u0, u1)), min(size, max(u0, u1))
        v0, v1 = max(0, min(v0, v1)), min(size, max(v0, v1))
        if u1 > u0 and v1 > v0:
            img[v0:v1, u0:u1] = color

    box(_VIEW_X[0], _VIEW_Z[0], _VIEW_X[1], 0.0, (150, 110, 75))  # table
    cube = (70, 170, 80) if cz > SUCCESS_HEIGHT else (200, 50, 45)
    box(cx - CUBE_HALF, cz - CUBE_HALF, cx + CUBE_HALF, cz + CUBE_HALF, cube)
    half = 0.04 * ap  # finger centre offset: open fingers span 8 cm
    finger_w, finger_h = 0.008, 0.035
    for side in (-1.0, 1.0):
        fx = ex + side * (half + finger_w / 2)
        box(fx - finger_w / 2, ez - finger_h / 2, fx + finger_w / 2, ez + finger_h / 2, (60, 60, 70))
    box(ex - half - finger_w, ez + finger_h / 2, ex + half + finger_w, ez + finger_h / 2 + 0.01, (60, 60, 70))
    box(ex - 0.006, ez + finger_h / 2 + 0.01, ex + 0.006, _VIEW_Z[1], (120, 120, 130))  # wrist

    # Top view inset: a quarter of the width, x across, y up, +-0.15 m.
    inset = size // 4
    u0, v0 = size - inset - 4, 4
    img[v0 : v0 + inset, u0 : u0 + inset] = (250, 250, 250)

    def ipx(x: float, y: float) -> tuple[int, int]:
        return (
            u0 + int(np.clip((x + 0.15) / 0.3, 0, 1) * (inset - 1)),
            v0 + int(np.clip(1 - (y + 0.15) / 0.3, 0, 1) * (inset - 1)),
        )

    for (x, y), color, r in (((cx, cy), cube, 2), ((ex, ey), (60, 60, 70), 1)):
        u, v = ipx(x, y)
        img[max(v0, v - r) : v + r + 1, max(u0, u - r) : u + r + 1] = color
    return img
