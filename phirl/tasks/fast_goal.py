"""The policy substep's arm goal in compiled code: robosuite's OSC_POSE goal, same operations.

At each control step robosuite's OSC controller turns the arm's part of the action into a goal
pose (``scale_action``, then ``compute_goal_pos`` / ``compute_goal_ori`` in the arm base's frame,
"achieved" goal mode, delta input). In Python that is about twenty small numpy calls through
``transform_utils`` (a tenth of a fast Lift step). :func:`arm_goal` does the same operations in
the same order in one numba call: elementwise arithmetic as numpy does it, and every matrix or
vector product through ``np.dot``, which numba hands to BLAS as numpy does (``pose_inv``'s
``R^T t``, ``pose_in_A_to_pose_in_B``'s 4 x 4 products, ``quat2mat``'s float32 dot and outer
product, the final 3 x 3 product). :func:`goal_agrees` checks the result against robosuite's own
functions for a given state and action; the fast path uses the compiled goal only where it
agrees to the bit on this machine's BLAS, and robosuite's functions otherwise (the two BLAS
libraries numpy and numba call could round differently on some CPU).
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numba import njit
from numba.extending import is_jitted
from robosuite.utils import transform_utils as tu

# robosuite compiles its ``quat2mat`` with numba itself (``macros.ENABLE_NUMBA``, the default);
# calling that very function keeps its float32 arithmetic exactly as robosuite does it.
_quat2mat = tu.quat2mat
#: Why the compiled goal cannot be used here, or None.
PROBLEM = None if is_jitted(_quat2mat) else "robosuite's numba is off (macros.ENABLE_NUMBA)"


@njit(cache=True)
def _axisangle2quat(vec: np.ndarray) -> np.ndarray:
    """The ``axisangle2quat`` of robosuite: (x, y, z, w)."""
    angle = np.sqrt(np.dot(vec, vec))
    q = np.zeros(4)
    # math.isclose(angle, 0.0) with its default tolerances: only an exact zero
    if angle == 0.0:
        q[3] = 1.0
        return q
    axis = vec / angle
    q[3] = np.cos(angle / 2.0)
    q[:3] = axis * np.sin(angle / 2.0)
    return q


@njit(cache=True)
def arm_goal(
    action: np.ndarray,
    input_min: np.ndarray,
    input_max: np.ndarray,
    action_scale: np.ndarray,
    input_transform: np.ndarray,
    output_transform: np.ndarray,
    origin_pos: np.ndarray,
    origin_ori: np.ndarray,
    ref_pos: np.ndarray,
    ref_ori: np.ndarray,
) -> tuple[np.ndarray, np.ndarray]:
    """OSC_POSE's goal (position, orientation matrix) in the arm base's frame for a 6-d action."""
    scaled = np.empty(6)
    for i in range(6):
        a = min(max(action[i], input_min[i]), input_max[i])  # np.clip
        scaled[i] = (a - input_transform[i]) * action_scale[i] + output_transform[i]
    # tu.pose_inv(tu.make_pose(origin_pos, origin_ori))
    base_inv = np.zeros((4, 4))
    rot_t = np.ascontiguousarray(origin_ori.T)
    base_inv[:3, :3] = rot_t
    base_inv[:3, 3] = -np.dot(rot_t, origin_pos)
    base_inv[3, 3] = 1.0
    # compute_goal_pos: the reference point in the base frame plus the delta
    world = np.eye(4)
    world[:3, 3] = ref_pos
    goal_pos = np.dot(base_inv, world)[:3, 3] + scaled[0:3]
    # compute_goal_ori: the delta rotation times the reference orientation in the base frame
    ref_pose = np.zeros((4, 4))
    ref_pose[:3, :3] = ref_ori
    ref_pose[:3, 3] = ref_pos
    ref_pose[3, 3] = 1.0
    eef_in_base = np.dot(base_inv, ref_pose)
    rotation = _quat2mat(_axisangle2quat(scaled[3:6]))
    goal_ori = np.dot(rotation, np.ascontiguousarray(eef_in_base[:3, :3]))
    return goal_pos, goal_ori


@njit(cache=True)
def panda_gripper_command(
    action: float,
    current: np.ndarray,
    speed: float,
    scaling: bool,
    input_min: np.ndarray,
    input_max: np.ndarray,
    action_scale: np.ndarray,
    input_transform: np.ndarray,
    output_transform: np.ndarray,
    actuator_min: np.ndarray,
    actuator_max: np.ndarray,
    ctrl: np.ndarray,
    index: np.ndarray,
    low: np.ndarray,
    high: np.ndarray,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The Panda gripper's policy substep: robosuite's arithmetic, elementwise, in its order.

    ``PandaGripper.format_action`` (the fingers' command moves by ``speed`` towards open or
    closed), ``SimpleGripController.set_goal``'s ``scale_action`` and its ``run_controller``
    (the goal mapped into the actuators' range), clipped into ``ctrl[index]`` as
    ``robot.control`` does. Returns the new ``current_action``, ``goal_qvel`` and ``vels``.
    """
    # np.sign as numpy's: -1, 0 (for either zero) or 1, and NaN for NaN
    sign = 1.0 if action > 0.0 else (-1.0 if action < 0.0 else (0.0 if action == 0.0 else action))
    n = actuator_min.shape[0]
    current_new = np.empty(n)
    goal = np.empty(n)
    vels = np.empty(n)
    for i in range(n):
        move = ((-1.0 if i == 0 else 1.0) * speed) * sign
        c = current[i if current.shape[0] == n else 0] + move
        current_new[i] = min(max(c, -1.0), 1.0)
        if scaling:
            a = min(max(current_new[i], input_min[i]), input_max[i])
            goal[i] = (a - input_transform[i]) * action_scale[i] + output_transform[i]
            h, lo = actuator_max[i], actuator_min[i]
            vels[i] = 0.5 * (h + lo) + 0.5 * (h - lo) * goal[i]
        else:
            goal[i] = current_new[i]
            vels[i] = goal[i]
        v = vels[i]
        ctrl[index[i]] = low[i] if v < low[i] else (high[i] if v > high[i] else v)
    return current_new, goal, vels


def panda_gripper_inputs(gripper: Any, controller: Any) -> tuple[Any, ...] | None:
    """:func:`panda_gripper_command`'s constant inputs, or None where it does not apply.

    It applies to robosuite's ``PandaGripper`` (two fingers, one action) on a
    ``SimpleGripController`` without an interpolator.
    """
    from robosuite.controllers.parts.gripper.simple_grip import SimpleGripController
    from robosuite.models.grippers.panda_gripper import PandaGripper

    if type(gripper) is not PandaGripper or type(controller) is not SimpleGripController:
        return None
    if controller.interpolator is not None or gripper.dof != 1:
        return None
    n = len(np.atleast_1d(controller.actuator_min))
    if n != 2:
        return None
    if controller.action_scale is None:  # robosuite computes them lazily, at the first scale_action
        controller.scale_action(np.zeros(n))

    def vec(x: Any) -> np.ndarray:
        return np.ascontiguousarray(np.broadcast_to(np.asarray(x, dtype=np.float64), (n,)))

    return (
        float(gripper.speed),
        bool(controller.use_action_scaling),
        vec(controller.input_min),
        vec(controller.input_max),
        vec(controller.action_scale),
        vec(controller.action_input_transform),
        vec(controller.action_output_transform),
        vec(controller.actuator_min),
        vec(controller.actuator_max),
    )


def arm_goal_inputs(arm: Any) -> tuple[np.ndarray, ...]:
    """The controller's action-scaling arrays as :func:`arm_goal` takes them (float64, 6-d)."""
    if arm.action_scale is None:  # robosuite computes them lazily, at the first scale_action
        arm.scale_action(np.zeros(6))
    return tuple(
        np.ascontiguousarray(np.broadcast_to(np.asarray(x, dtype=np.float64), (6,)))
        for x in (
            arm.input_min,
            arm.input_max,
            arm.action_scale,
            arm.action_input_transform,
            arm.action_output_transform,
        )
    )


def robosuite_goal(
    arm: Any,
    action: np.ndarray,
    origin_pos: np.ndarray,
    origin_ori: np.ndarray,
    ref_pos: np.ndarray,
    ref_ori: np.ndarray,
) -> tuple[np.ndarray, np.ndarray]:
    """The goal as robosuite's own functions compute it (``scale_action``, ``transform_utils``)."""
    scaled = arm.scale_action(action)
    base_inv = tu.pose_inv(tu.make_pose(origin_pos, origin_ori))
    world = np.eye(4)
    world[:3, 3] = ref_pos
    goal_pos = tu.pose_in_A_to_pose_in_B(world, base_inv)[:3, 3] + scaled[0:3]
    eef_in_base = tu.pose_in_A_to_pose_in_B(tu.make_pose(ref_pos, ref_ori), base_inv)
    rotation = tu.quat2mat(tu.axisangle2quat(scaled[3:6]))
    return goal_pos, np.dot(rotation, eef_in_base[:3, :3])


#: :func:`goal_agrees`'s answer, once per process (it depends on the BLAS and CPU, not the arm).
_AGREES: bool | None = None


@njit(cache=True)
def _sin_cos(x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    return np.sin(x), np.cos(x)


def _transcendentals_agree(rng: np.random.Generator, n: int = 100_000) -> bool:
    """Whether numba's ``sin`` / ``cos`` (the C library's) give numpy's bits on half-angles.

    numpy may take its own SIMD versions on some CPUs; :func:`arm_goal` uses them on
    ``angle / 2`` of the action's rotation (at most a few radians).
    """
    x = rng.uniform(0.0, 4.0, n)
    ours = _sin_cos(x)
    return bool(np.array_equal(ours[0], np.sin(x)) and np.array_equal(ours[1], np.cos(x)))


def _rotation(rng: np.random.Generator) -> np.ndarray:
    """A random rotation matrix in float64 (MuJoCo's quaternion conversion), like a site's xmat."""
    import mujoco

    q = rng.normal(size=4)
    out = np.empty(9)
    mujoco.mju_quat2Mat(out, q / np.linalg.norm(q))
    return out.reshape(3, 3)


def goal_agrees(arm: Any, rng: np.random.Generator | None = None, trials: int = 512) -> bool:
    """Whether :func:`arm_goal` equals robosuite's goal to the bit on random poses and actions.

    Rotations are random and float64 (as a site's orientation from the simulator), positions and
    actions uniform draws (actions beyond the input range too, which both clip), a zero rotation
    among them; numba's and numpy's ``sin`` / ``cos`` are compared besides on 100,000 angles.
    Without ``rng`` the check runs once per process (seed 0) and its answer is kept: robosuite
    makes new controllers at resets, and the answer depends on the arithmetic, not on the
    controller's numbers. The env tests compare the fast goal with robosuite's own ``set_goal``
    on live states too.
    """
    global _AGREES
    if PROBLEM is not None:
        return False
    if rng is None:
        if _AGREES is None:
            _AGREES = goal_agrees(arm, np.random.default_rng(0), trials)
        return _AGREES
    if not _transcendentals_agree(rng):
        return False
    inputs = arm_goal_inputs(arm)
    for k in range(trials):
        op, oo = rng.uniform(-1, 1, 3), _rotation(rng)
        rp, ro = rng.uniform(-1, 1, 3), _rotation(rng)
        action = rng.uniform(-1.3, 1.3, 6)
        if k == 0:
            action[3:6] = 0.0
        ours = arm_goal(action, *inputs, op, oo, rp, ro)
        theirs = robosuite_goal(arm, action, op, oo, rp, ro)
        if not (np.array_equal(ours[0], theirs[0]) and np.array_equal(ours[1], theirs[1])):
            return False
    return True
