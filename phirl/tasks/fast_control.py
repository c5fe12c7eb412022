"""A fast step for robosuite's Panda + OSC_POSE tasks: the same torques, in compiled code.

robosuite spends about nine tenths of a Lift step in Python around the physics: at each of the 25
physics substeps of a 20 Hz control step its OSC controller looks up sites and Jacobians by name,
copies arrays, builds the mass matrix and the operational-space matrices, and the env updates
every observable. :class:`FastOSCStepper` does one control step with robosuite's own objects where
they decide something, and compiled code for the rest:

- the policy substep's decisions are robosuite's: after ``mj_step1`` the arm's goal comes from the
  action (action scaling, goal pose in the arm base's frame) and the gripper's command from its
  goal, clipped to the actuators' ``ctrlrange``, constant over the step as in robosuite with no
  interpolator; both by robosuite's own operations in its order, compiled
  (:mod:`phirl.tasks.fast_goal`, the same bits; robosuite's functions where that check fails or
  with ``compiled_goal=False``), and by robosuite's controllers themselves on an episode's first
  step;
- every substep's arm torques come from one numba loop that calls MuJoCo's C API itself
  (``mj_step1``, ``mj_jacSite``, ``mj_fullM``, the OSC_POSE law, clip into ``ctrl``,
  ``mj_step2``): the law of ``robosuite.controllers.parts.arm.osc`` (pose error in the base frame,
  velocity error relative to the arm base, uncoupled or full operational-space inertia,
  gravity/Coriolis compensation ``qfrc_bias``, nullspace torques towards the initial joints);
- then robosuite's ``_post_action`` (reward, done) as in ``env.step``.

What it leaves out: robosuite's per-substep ``_update_observables()`` (it only advances sampling
timers and caches; :class:`~phirl.tasks.robosuite_tasks.RobosuiteTaskEnv` computes every
observation afresh after the step, ``force_update=True``) and the robot's history buffers
(``recent_qpos``, ``recent_torques``, ``recent_ee_*``), which Lift's and PickPlaceCan's rewards
and observations never read; :data:`FAST_ENVS` names the envs it is checked on.

:func:`unsupported` says why an env cannot take this path (another env, robot, controller,
impedance mode, an interpolator, full physics, no MuJoCo library to call); the env then uses
robosuite's own step, with a warning.
"""

from __future__ import annotations

import ctypes
import glob
import os
from typing import Any, NamedTuple

import mujoco
import numpy as np
from llvmlite import ir
from numba import njit, types
from numba.extending import intrinsic

from phirl.tasks.fast_goal import (
    arm_goal,
    arm_goal_inputs,
    goal_agrees,
    panda_gripper_command,
    panda_gripper_inputs,
)


def _load_mujoco_c() -> tuple[np.ndarray | None, str | None]:
    """Addresses of MuJoCo's C functions (the library the bindings loaded) for compiled calls.

    Returns ``[mj_step1, mj_step2, mj_jacSite, mj_fullM]`` as int64 addresses (so the compiled
    loop takes them as arguments and numba can cache it), or None and the reason.
    """
    folder = os.path.dirname(mujoco.__file__)
    names = glob.glob(os.path.join(folder, "libmujoco.so*")) + glob.glob(
        os.path.join(folder, "libmujoco*.dylib")
    )
    names += glob.glob(os.path.join(folder, "mujoco.dll"))
    if not names:
        return None, f"MuJoCo's shared library is not in {folder}"
    try:
        lib = ctypes.CDLL(names[0])
        fns = [getattr(lib, name) for name in ("mj_step1", "mj_step2", "mj_jacSite", "mj_fullM")]
    except (OSError, AttributeError) as exc:
        return None, f"cannot use {names[0]}: {exc}"
    return np.array([ctypes.cast(fn, ctypes.c_void_p).value for fn in fns], dtype=np.int64), None


_C_FUNCTIONS, _C_PROBLEM = _load_mujoco_c()


# Calls through a C function address given as an int64 (pointers, too, go as 64-bit integers: the
# same registers in the x86-64 and AArch64 C ABIs). Signatures are MuJoCo 3.3's mujoco.h.
@intrinsic
def _call2(typingctx: Any, fn: Any, a: Any, b: Any) -> Any:
    """``void fn(void* a, void* b)``: mj_step1, mj_step2."""

    def codegen(context: Any, builder: Any, signature: Any, args: Any) -> Any:
        i64 = ir.IntType(64)
        ftype = ir.FunctionType(ir.VoidType(), [i64, i64])
        builder.call(builder.inttoptr(args[0], ftype.as_pointer()), [args[1], args[2]])
        return context.get_dummy_value()

    return types.void(types.int64, types.int64, types.int64), codegen


@intrinsic
def _call3(typingctx: Any, fn: Any, a: Any, b: Any, c: Any) -> Any:
    """``void fn(void* a, void* b, void* c)``: mj_fullM."""

    def codegen(context: Any, builder: Any, signature: Any, args: Any) -> Any:
        i64 = ir.IntType(64)
        ftype = ir.FunctionType(ir.VoidType(), [i64, i64, i64])
        builder.call(builder.inttoptr(args[0], ftype.as_pointer()), list(args[1:]))
        return context.get_dummy_value()

    return types.void(types.int64, types.int64, types.int64, types.int64), codegen


@intrinsic
def _call4i(typingctx: Any, fn: Any, a: Any, b: Any, c: Any, d: Any, e: Any) -> Any:
    """``void fn(void* a, void* b, void* c, void* d, int e)``: mj_jacSite."""

    def codegen(context: Any, builder: Any, signature: Any, args: Any) -> Any:
        i64, i32 = ir.IntType(64), ir.IntType(32)
        ftype = ir.FunctionType(ir.VoidType(), [i64, i64, i64, i64, i32])
        site = builder.trunc(args[5], i32)
        builder.call(builder.inttoptr(args[0], ftype.as_pointer()), [*args[1:5], site])
        return context.get_dummy_value()

    return types.void(types.int64, types.int64, types.int64, types.int64, types.int64, types.int64), codegen


@njit(cache=True)
def _orientation_error(desired: np.ndarray, current: np.ndarray) -> np.ndarray:
    """Axis-angle orientation error between two rotation matrices (robosuite's definition)."""
    rc1, rc2, rc3 = current[0:3, 0], current[0:3, 1], current[0:3, 2]
    rd1, rd2, rd3 = desired[0:3, 0], desired[0:3, 1], desired[0:3, 2]
    return 0.5 * (np.cross(rc1, rd1) + np.cross(rc2, rd2) + np.cross(rc3, rd3))


@njit(cache=True)
def _matmul(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Small dense product by loops (BLAS's call overhead dominates at these sizes)."""
    n, k = a.shape
    m = b.shape[1]
    out = np.zeros((n, m))
    for i in range(n):
        for p in range(k):
            aip = a[i, p]
            for j in range(m):
                out[i, j] += aip * b[p, j]
    return out


@njit(cache=True)
def _matvec(a: np.ndarray, x: np.ndarray) -> np.ndarray:
    n, k = a.shape
    out = np.zeros(n)
    for i in range(n):
        acc = 0.0
        for p in range(k):
            acc += a[i, p] * x[p]
        out[i] = acc
    return out


#: Smallest Cholesky pivot, relative to the largest diagonal entry, for which a symmetric positive
#: definite matrix is inverted by Cholesky; below it (near a singular arm pose) the kernel uses the
#: same LAPACK pseudo-inverse as robosuite, whose result there depends on its cut-off.
SPD_PIVOT = 1e-4


@njit(cache=True)
def _spd_inverse(a: np.ndarray, fallback_pinv: bool) -> np.ndarray:
    """Inverse of a small symmetric positive definite matrix by Cholesky, loops only.

    For well-conditioned matrices it equals ``np.linalg.inv`` and ``np.linalg.pinv`` to rounding
    (robosuite's ``opspace_matrices`` uses those); otherwise it falls back to ``pinv`` (or ``inv``).
    """
    n = a.shape[0]
    dmax = 0.0
    for i in range(n):
        dmax = max(dmax, a[i, i])
    low = np.zeros((n, n))
    for j in range(n):
        s = a[j, j]
        for k in range(j):
            s -= low[j, k] * low[j, k]
        if not s > SPD_PIVOT * dmax:
            return np.linalg.pinv(a) if fallback_pinv else np.linalg.inv(a)
        low[j, j] = np.sqrt(s)
        for i in range(j + 1, n):
            t = a[i, j]
            for k in range(j):
                t -= low[i, k] * low[j, k]
            low[i, j] = t / low[j, j]
    inv_low = np.zeros((n, n))
    for i in range(n):
        inv_low[i, i] = 1.0 / low[i, i]
        for j in range(i):
            t = 0.0
            for k in range(j, i):
                t -= low[i, k] * inv_low[k, j]
            inv_low[i, j] = t / low[i, i]
    out = np.empty((n, n))
    for i in range(n):
        for j in range(i, n):
            t = 0.0
            for k in range(j, n):
                t += inv_low[k, i] * inv_low[k, j]
            out[i, j] = t
            out[j, i] = t
    return out


@njit(cache=True)
def osc_pose_torques(
    origin_pos: np.ndarray,
    origin_ori: np.ndarray,
    goal_pos: np.ndarray,
    goal_ori: np.ndarray,
    ref_pos: np.ndarray,
    ref_ori: np.ndarray,
    jac_ref: np.ndarray,
    jac_origin: np.ndarray,
    qvel: np.ndarray,
    qpos: np.ndarray,
    full_mass: np.ndarray,
    qfrc_bias: np.ndarray,
    qvel_index: np.ndarray,
    qpos_index: np.ndarray,
    gains: np.ndarray,
    initial_joint: np.ndarray,
    uncouple: bool,
) -> np.ndarray:
    """OSC_POSE arm torques (before actuator clipping) for one physics substep.

    ``jac_ref`` / ``jac_origin``: the 6 x nv Jacobians (position rows, then rotation rows) of the
    end-effector site and the arm's base (``<arm>_center``) site; ``full_mass``: ``mj_fullM``'s
    nv x nv mass matrix; ``goal_pos`` / ``goal_ori`` in the arm base's frame, as the controller
    stores them; ``gains``: kp (6) then kd (6). The law is robosuite's
    ``OperationalSpaceController.run_controller`` with ``opspace_matrices`` and
    ``nullspace_torques``; inverses by Cholesky where well conditioned (:func:`_spd_inverse`),
    small products by loops (BLAS's call overhead dominates at these sizes).
    """
    n = qvel_index.shape[0]
    nv = qvel.shape[0]
    desired_pos = origin_pos + _matvec(origin_ori, goal_pos)
    desired_ori = _matmul(origin_ori, goal_ori)
    ori_error = _orientation_error(desired_ori, ref_ori)

    vel = np.zeros(12)  # ref pos, ref ori, base pos, base ori velocities: J @ qvel
    for r in range(6):
        a = 0.0
        b = 0.0
        for c in range(nv):
            a += jac_ref[r, c] * qvel[c]
            b += jac_origin[r, c] * qvel[c]
        vel[r] = a
        vel[6 + r] = b
    desired_force = np.empty(3)
    desired_torque = np.empty(3)
    for r in range(3):
        desired_force[r] = (desired_pos[r] - ref_pos[r]) * gains[r] - (vel[r] - vel[6 + r]) * gains[6 + r]
        desired_torque[r] = ori_error[r] * gains[3 + r] - (vel[3 + r] - vel[9 + r]) * gains[9 + r]

    j_full = np.empty((6, n))
    mass = np.empty((n, n))
    joint_pos = np.empty(n)
    joint_vel = np.empty(n)
    bias = np.empty(n)
    for a in range(n):
        ia = qvel_index[a]
        for r in range(6):
            j_full[r, a] = jac_ref[r, ia]
        for b in range(n):
            mass[a, b] = full_mass[ia, qvel_index[b]]
        joint_pos[a] = qpos[qpos_index[a]]
        joint_vel[a] = qvel[ia]
        bias[a] = qfrc_bias[ia]
    j_t = np.ascontiguousarray(j_full.transpose())

    # opspace_matrices
    mass_inv = _spd_inverse(mass, False)
    m_jt = _matmul(mass_inv, j_t)  # M^-1 J^T, n x 6
    lambda_full_inv = _matmul(j_full, m_jt)
    lambda_full = _spd_inverse(lambda_full_inv, True)
    # J_pos M^-1 J_pos^T and J_ori M^-1 J_ori^T are the diagonal blocks of J M^-1 J^T.
    lambda_pos = _spd_inverse(np.ascontiguousarray(lambda_full_inv[0:3, 0:3]), True)
    lambda_ori = _spd_inverse(np.ascontiguousarray(lambda_full_inv[3:6, 3:6]), True)
    jbar = _matmul(m_jt, lambda_full)
    nullspace = -_matmul(jbar, j_full)
    for i in range(n):
        nullspace[i, i] += 1.0

    wrench = np.empty(6)
    if uncouple:
        wrench[0:3] = _matvec(lambda_pos, desired_force)
        wrench[3:6] = _matvec(lambda_ori, desired_torque)
    else:
        desired = np.empty(6)
        desired[0:3] = desired_force
        desired[3:6] = desired_torque
        wrench[:] = _matvec(lambda_full, desired)
    torques = _matvec(j_t, wrench) + bias

    # nullspace_torques, joint_kp = 10
    joint_kp = 10.0
    joint_kv = np.sqrt(joint_kp) * 2
    pose_torques = _matvec(mass, joint_kp * (initial_joint - joint_pos) - joint_kv * joint_vel)
    torques += _matvec(np.ascontiguousarray(nullspace.transpose()), pose_torques)
    return torques


@njit(cache=True)
def clip_into(
    ctrl: np.ndarray, index: np.ndarray, values: np.ndarray, low: np.ndarray, high: np.ndarray
) -> None:
    """``ctrl[index] = clip(values, low, high)`` without numpy's per-call overhead."""
    for i in range(index.shape[0]):
        v = values[i]
        ctrl[index[i]] = low[i] if v < low[i] else (high[i] if v > high[i] else v)


@njit(cache=True)
def _substeps(
    fns: np.ndarray,
    model: int,
    data: int,
    count: int,
    site_xpos: np.ndarray,
    site_xmat: np.ndarray,
    qvel: np.ndarray,
    qpos: np.ndarray,
    qfrc_bias: np.ndarray,
    qm: np.ndarray,
    ctrl: np.ndarray,
    jac: np.ndarray,
    mass: np.ndarray,
    ids: np.ndarray,
    qvel_index: np.ndarray,
    qpos_index: np.ndarray,
    act: np.ndarray,
    low: np.ndarray,
    high: np.ndarray,
    goal_pos: np.ndarray,
    goal_ori: np.ndarray,
    gains: np.ndarray,
    initial_joint: np.ndarray,
    uncouple: bool,
    first_step1_done: bool,
    first_ctrl_done: bool,
) -> np.ndarray:
    """``count`` physics substeps with OSC_POSE torques, MuJoCo called from here (no Python between).

    ``first_step1_done``: the first substep's ``mj_step1`` has run already (the policy substep,
    whose state the goal was set from); ``first_ctrl_done``: its torques are in ``ctrl`` too.

    ``model`` / ``data``: the ``mjModel*`` / ``mjData*`` addresses; the arrays are views into that
    ``mjData`` (so they see each ``mj_step1``'s results) and buffers: ``jac`` 12 x nv (the ref
    site's Jacobian rows, then the base site's), ``mass`` nv x nv. ``ids``: ref site, base site.
    Returns the last substep's torques before clipping.
    """
    nv = qvel.shape[0]
    jac_ref = jac[0:6]
    jac_origin = jac[6:12]
    origin = ids[1]
    ref = ids[0]
    torques = np.zeros(qvel_index.shape[0])
    step1, step2, jac_site, full_m = fns[0], fns[1], fns[2], fns[3]
    jac_at = jac.ctypes.data
    row = nv * 8  # bytes per Jacobian row
    for i in range(count):
        if i > 0 or not first_step1_done:
            _call2(step1, model, data)
        if i == 0 and first_ctrl_done:
            _call2(step2, model, data)
            continue
        _call4i(jac_site, model, data, jac_at, jac_at + 3 * row, ref)
        _call4i(jac_site, model, data, jac_at + 6 * row, jac_at + 9 * row, origin)
        _call3(full_m, model, mass.ctypes.data, qm.ctypes.data)
        torques = osc_pose_torques(
            site_xpos[origin],
            site_xmat[origin].reshape(3, 3),
            goal_pos,
            goal_ori,
            site_xpos[ref],
            site_xmat[ref].reshape(3, 3),
            jac_ref,
            jac_origin,
            qvel,
            qpos,
            mass,
            qfrc_bias,
            qvel_index,
            qpos_index,
            gains,
            initial_joint,
            uncouple,
        )
        clip_into(ctrl, act, torques, low, high)
        _call2(step2, model, data)
    return torques


#: robosuite envs the fast path is checked against (tests/phirl/tasks/test_fast_control.py). It does
#: not update the robot's history buffers (``recent_qpos``, ``recent_torques``, ``recent_ee_*``),
#: which these envs' rewards and observations never read (Wipe's reward does).
FAST_ENVS = ("Lift", "PickPlaceCan")


def unsupported(env: Any) -> str | None:
    """Why ``env`` (a robosuite env) cannot use the fast step, or None when it can."""
    from robosuite.controllers.composite.composite_controller import CompositeController
    from robosuite.controllers.parts.arm.osc import OperationalSpaceController
    from robosuite.controllers.parts.gripper.simple_grip import SimpleGripController

    if _C_FUNCTIONS is None:
        return str(_C_PROBLEM)
    if type(env).__name__ not in FAST_ENVS:
        return f"env {type(env).__name__} (the fast path is checked on {', '.join(FAST_ENVS)} only)"
    if not getattr(env, "lite_physics", False):
        return "the env runs full physics (lite_physics=False)"
    if len(env.robots) != 1:
        return f"{len(env.robots)} robots"
    robot = env.robots[0]
    if type(robot.composite_controller) is not CompositeController:
        return f"composite controller {type(robot.composite_controller).__name__}, not BASIC"
    if robot.arms != ["right"]:
        return f"arms {robot.arms}"
    for part, controller in robot.part_controllers.items():
        if part == "right":
            if type(controller) is not OperationalSpaceController:
                return f"arm controller {type(controller).__name__}, not OSC"
            if not controller.use_ori:
                return "OSC_POSITION (no orientation control)"
            if controller.impedance_mode != "fixed":
                return f"impedance mode {controller.impedance_mode!r}"
            if controller.input_ref_frame != "base":
                return f"input reference frame {controller.input_ref_frame!r}"
            if controller.interpolator_pos is not None or controller.interpolator_ori is not None:
                return "an interpolator on the arm controller"
            if not controller.lite_physics:
                return "the arm controller runs full physics"
            if controller.num_ref_sites != 1:
                return "several reference sites"
            if controller.input_type != "delta":
                return f"input type {controller.input_type!r}"
            if getattr(controller, "_goal_update_mode", "achieved") != "achieved":
                return f"goal update mode {controller._goal_update_mode!r}"
            if controller.position_limits is not None or np.array(controller.orientation_limits).any():
                return "position or orientation limits on the arm controller"
        elif part == "right_gripper":
            if type(controller) is not SimpleGripController:
                return f"gripper controller {type(controller).__name__}"
            if controller.interpolator is not None:
                return "an interpolator on the gripper controller"
        else:
            return f"a controlled part {part!r}"
    return None


class _Views(NamedTuple):
    """Numpy views into one MjData's arrays (what the kernel reads and writes)."""

    origin_pos: np.ndarray
    origin_ori: np.ndarray
    ref_pos: np.ndarray
    ref_ori: np.ndarray
    qvel: np.ndarray
    qpos: np.ndarray
    qfrc_bias: np.ndarray
    ctrl: np.ndarray
    qm: np.ndarray
    site_xpos: np.ndarray
    site_xmat: np.ndarray


class FastOSCStepper:
    """One robosuite control step with compiled OSC torques at substeps 1..n-1 (module docstring)."""

    def __init__(self, env: Any, compiled_goal: bool = True) -> None:
        """Step ``env`` fast; ``compiled_goal``: the arm goal and gripper command compiled.

        Compiled only where they are robosuite's to the bit (:mod:`phirl.tasks.fast_goal`); with
        ``compiled_goal=False``, robosuite's functions.
        """
        self.compiled_goal = bool(compiled_goal)
        reason = unsupported(env)
        if reason is not None:
            raise ValueError(f"the fast control path does not support this env: {reason}")
        self.env = env
        self._data_ptr: Any = None
        self._goal_arm: Any = None
        self._goal_inputs: tuple[np.ndarray, ...] | None = None
        self._gripper_inputs: dict[str, tuple[Any, ...]] = {}

    def _bind(self) -> None:
        """Look up ids, index arrays and array views for the current sim (robosuite rebuilds it)."""
        env = self.env
        robot = env.robots[0]
        ctrl = robot.part_controllers["right"]
        model, data = env.sim.model._model, env.sim.data._data
        self._model, self._data = model, data
        self._ref_id = int(model.site(ctrl.ref_name).id)
        center = f"{ctrl.naming_prefix}{ctrl.part_name}_center"
        self._origin_id = int(model.site(center).id)
        self._qvel_index = np.asarray(ctrl.qvel_index, dtype=np.int64)
        self._qpos_index = np.asarray(ctrl.qpos_index, dtype=np.int64)
        nv = model.nv
        self._jac = np.zeros((12, nv))
        self._jac_ref, self._jac_origin = self._jac[0:6], self._jac[6:12]
        self._mass = np.zeros((nv, nv))
        self._ids = np.array([self._ref_id, self._origin_id], dtype=np.int64)
        # Views into MjData's own memory (valid while this MjData lives).
        self._views = _Views(
            origin_pos=data.site_xpos[self._origin_id],
            origin_ori=data.site_xmat[self._origin_id].reshape(3, 3),
            ref_pos=data.site_xpos[self._ref_id],
            ref_ori=data.site_xmat[self._ref_id].reshape(3, 3),
            qvel=data.qvel,
            qpos=data.qpos,
            qfrc_bias=data.qfrc_bias,
            ctrl=data.ctrl,
            qm=data.qM,
            site_xpos=data.site_xpos,
            site_xmat=data.site_xmat.reshape(-1, 9),
        )
        self._other_parts = [
            part
            for part in robot.part_controllers
            if part != "right" and robot._enabled_parts.get(part, False)
        ]
        # Each controlled part's actuator indices and control range (robot.control clips to it).
        self._part_actuators: dict[str, tuple[np.ndarray, np.ndarray, np.ndarray]] = {}
        for part in [*self._other_parts, "right"]:
            index = np.asarray(robot._ref_actuators_indexes_dict[part], dtype=np.int64)
            ranges = model.actuator_ctrlrange[index]
            self._part_actuators[part] = (index, ranges[:, 0].copy(), ranges[:, 1].copy())
        self._act, self._low, self._high = self._part_actuators["right"]
        self._substeps = int(env.control_timestep / env.model_timestep)
        self._no_sensors = int(mujoco.mjtDisableBit.mjDSBL_SENSOR)
        self._data_ptr = data
        self._take_goal(ctrl)
        self._bind_goal(ctrl)

    def _bind_goal(self, arm: Any) -> None:
        """Use the compiled arm goal (:mod:`phirl.tasks.fast_goal`) where it is robosuite's to the bit."""
        self._goal_arm = arm
        exact = self.compiled_goal and goal_agrees(arm)
        self._goal_inputs = arm_goal_inputs(arm) if exact else None
        robot = self.env.robots[0]
        grippers = robot.composite_controller.grippers
        self._gripper_inputs = {}
        for part in self._other_parts if self.compiled_goal else []:
            inputs = panda_gripper_inputs(grippers.get(part), robot.part_controllers[part])
            if inputs is not None:
                self._gripper_inputs[part] = inputs

    def _take_goal(self, ctrl: Any) -> None:
        """The controller's goal and gains, as set at the policy step (constant over the substeps)."""
        self._ctrl = ctrl
        self._goal_pos = np.ascontiguousarray(ctrl.goal_pos, dtype=np.float64)
        self._goal_ori = np.ascontiguousarray(ctrl.goal_ori, dtype=np.float64)
        self._gains = np.concatenate(
            [np.asarray(ctrl.kp, dtype=np.float64), np.asarray(ctrl.kd, dtype=np.float64)]
        )
        self._initial_joint = np.ascontiguousarray(ctrl.initial_joint, dtype=np.float64)
        self._uncouple = bool(ctrl.uncoupling)

    def arm_torques(self) -> np.ndarray:
        """The arm's torques for the current MuJoCo state (after ``mj_step1``), before clipping.

        Uses the goal taken from the controller at the last :meth:`_take_goal` (each step's policy
        substep); does not change the simulation.
        """
        model, data = self._model, self._data
        jr, jo = self._jac_ref, self._jac_origin
        v = self._views
        mujoco.mj_jacSite(model, data, jr[0:3], jr[3:6], self._ref_id)
        mujoco.mj_jacSite(model, data, jo[0:3], jo[3:6], self._origin_id)
        mujoco.mj_fullM(model, self._mass, v.qm)
        return osc_pose_torques(
            v.origin_pos,
            v.origin_ori,
            self._goal_pos,
            self._goal_ori,
            v.ref_pos,
            v.ref_ori,
            jr,
            jo,
            v.qvel,
            v.qpos,
            self._mass,
            v.qfrc_bias,
            self._qvel_index,
            self._qpos_index,
            self._gains,
            self._initial_joint,
            self._uncouple,
        )

    def step(self, action: np.ndarray) -> tuple[float, bool, dict[str, Any]]:
        """``env.step(action)`` without its observations: returns reward, done, info."""
        self.step_physics(action)
        return self.env._post_action(action)

    def step_physics(self, action: np.ndarray) -> None:
        """``env.step(action)`` up to its ``_post_action`` (reward, done): the control step itself."""
        env = self.env
        if env.done:
            raise ValueError("executing action in terminated episode")
        if len(action) != env.action_dim:
            raise ValueError(f"the env takes {env.action_dim}-d actions, got {len(action)}")
        if self._data_ptr is not env.sim.data._data:
            self._bind()
        env.timestep += 1
        # Sensors feed nothing back into the dynamics and are read only after the step: MuJoCo
        # computes them at the last substep alone (robosuite's path computes them at every one).
        opt = self._model.opt
        flags = opt.disableflags
        opt.disableflags = flags | self._no_sensors
        try:
            env.sim.step1()
            stale = self._policy_substep(action)
            self._run_substeps(self._substeps - 1, True, stale)
        finally:
            opt.disableflags = flags
        torques = self._run_substeps(1, self._substeps == 1, stale and self._substeps == 1)
        # As robosuite's controller is after a step: its last torques, and its cache marked for a
        # refresh at the next policy substep.
        self._ctrl.torques = torques
        self._ctrl.new_update = True
        env.cur_time += env.control_timestep

    def _policy_substep(self, action: np.ndarray) -> bool:
        """Goals and the other parts' commands at the first substep; True right after a reset."""
        env = self.env
        # The policy substep as robosuite's robot.control does it: the goal from the action (arm:
        # scaling, pose in the base frame; gripper: its command), then the gripper's command,
        # constant over the step. The arm's torques for all substeps come from the kernel.
        robot = env.robots[0]
        composite = robot.composite_controller
        arm = robot.part_controllers["right"]  # robosuite may make new controllers on reset
        # Right after a reset the arm controller's kinematics cache is still the reset's (its
        # ``new_update`` is off), and robosuite's first torques of the episode come from it; take
        # those from robosuite itself, so they stay the same.
        stale = not arm.new_update
        if stale:
            composite.update_state()
            composite.set_goal(action)
        else:
            self._set_goal(action)
        ctrl = self._views.ctrl
        parts = [*self._other_parts, "right"] if stale else self._other_parts
        for part in parts:
            if not stale and part in self._gripper_inputs:
                continue  # its command is in ctrl already (_set_goal, compiled)
            controller = robot.part_controllers[part]
            command = controller.run_controller() if stale else self._gripper_command(controller)
            index, low, high = self._part_actuators[part]
            ctrl[index] = np.clip(command, low, high)
        self._take_goal(arm)
        return stale

    def _set_goal(self, action: np.ndarray) -> None:
        """The policy substep's goals, as ``composite.update_state(); composite.set_goal(action)``.

        The arm's goal is robosuite's ``scale_action`` / ``compute_goal_pos`` / ``compute_goal_ori``
        with the reference and origin poses read from the sim (what the arm controller's
        ``update`` would read), without that update's Jacobians and mass matrix, which only
        robosuite's torque computation uses and the kernel computes itself: compiled
        (:func:`~phirl.tasks.fast_goal.arm_goal`, the same operations) where that is robosuite's
        to the bit, robosuite's ``transform_utils`` calls otherwise. The Panda gripper's goal and
        command likewise (:func:`~phirl.tasks.fast_goal.panda_gripper_command`, straight into
        ``ctrl``); another gripper goes through robosuite's ``format_action`` and ``scale_action``.
        """
        from robosuite.utils import transform_utils as tu

        robot = self.env.robots[0]
        composite = robot.composite_controller
        arm = robot.part_controllers["right"]
        if arm is not self._goal_arm:  # robosuite made new controllers (a reset can)
            self._bind_goal(arm)
        data = self._data
        origin_pos = np.array(data.site_xpos[self._origin_id])
        origin_ori = np.array(data.site_xmat[self._origin_id].reshape(3, 3))
        arm.update_origin(origin_pos, origin_ori)
        arm.ref_pos[:] = data.site_xpos[self._ref_id]
        arm.ref_ori_mat[:, :] = data.site_xmat[self._ref_id].reshape(3, 3)
        for part, controller in robot.part_controllers.items():
            start, end = composite._action_split_indexes[part]
            part_action = action[start:end]
            if part == "right":
                if self._goal_inputs is not None:
                    arm.goal_pos, arm.goal_ori = arm_goal(
                        part_action, *self._goal_inputs, origin_pos, origin_ori, arm.ref_pos, arm.ref_ori_mat
                    )
                    continue
                # robosuite's compute_goal_pos / compute_goal_ori ("achieved" mode, base frame)
                # with the same transform_utils calls, so the same numbers to the bit, less the
                # unused quaternion of mat2pose and the repeated pose inversions.
                scaled = arm.scale_action(part_action)
                base_inv = tu.pose_inv(tu.make_pose(origin_pos, origin_ori))
                world = np.eye(4)
                world[:3, 3] = arm.ref_pos
                arm.goal_pos = tu.pose_in_A_to_pose_in_B(world, base_inv)[:3, 3] + scaled[0:3]
                eef_in_base = tu.pose_in_A_to_pose_in_B(tu.make_pose(arm.ref_pos, arm.ref_ori_mat), base_inv)
                rotation_error = tu.quat2mat(tu.axisangle2quat(scaled[3:6]))
                arm.goal_ori = np.dot(rotation_error, eef_in_base[:3, :3])
                continue
            gripper = composite.grippers.get(part)
            compiled = self._gripper_inputs.get(part)
            if compiled is not None and gripper is not None:
                index, low, high = self._part_actuators[part]
                gripper.current_action, controller.goal_qvel, controller.vels = panda_gripper_command(
                    float(part_action[0]),
                    np.asarray(gripper.current_action, dtype=np.float64),
                    *compiled,
                    self._views.ctrl,
                    index,
                    low,
                    high,
                )
                controller.new_update = True
                continue
            if gripper is not None:
                part_action = gripper.format_action(part_action)
            self._gripper_goal(controller, part_action)

    @staticmethod
    def _gripper_goal(controller: Any, action: np.ndarray) -> None:
        """SimpleGripController's ``set_goal`` without its state update (joint copies it never uses)."""
        controller.goal_qvel = controller.scale_action(action) if controller.use_action_scaling else action

    @staticmethod
    def _gripper_command(controller: Any) -> np.ndarray:
        """SimpleGripController's ``run_controller`` (no interpolator): the goal in its ctrl range."""
        desired = np.array(controller.goal_qvel)
        if controller.use_action_scaling:
            low, high = controller.actuator_min, controller.actuator_max
            desired = 0.5 * (high + low) + 0.5 * (high - low) * desired
        controller.vels = desired
        controller.new_update = True
        return desired

    def _run_substeps(self, count: int, first_step1_done: bool, first_ctrl_done: bool) -> np.ndarray:
        """``count`` substeps in the kernel; returns the last one's torques (zeros if none)."""
        if count <= 0:
            return np.zeros(self._qvel_index.shape[0])
        v = self._views
        return _substeps(
            _C_FUNCTIONS,
            self._model._address,
            self._data._address,
            count,
            v.site_xpos,
            v.site_xmat,
            v.qvel,
            v.qpos,
            v.qfrc_bias,
            v.qm,
            v.ctrl,
            self._jac,
            self._mass,
            self._ids,
            self._qvel_index,
            self._qpos_index,
            self._act,
            self._low,
            self._high,
            self._goal_pos,
            self._goal_ori,
            self._gains,
            self._initial_joint,
            self._uncouple,
            first_step1_done,
            first_ctrl_done,
        )
