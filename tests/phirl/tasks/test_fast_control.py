"""The fast control path against robosuite's own step: torques per substep, then whole episodes."""

from __future__ import annotations

import warnings

import numpy as np
import pytest

pytest.importorskip("robosuite")

from phirl.demos.operators.robosuite_ops import ARM_SKILLS, PickOperator
from phirl.tasks import make_env

#: Agreement of a state entry (time, qpos, qvel) after one control step from the same state.
#: Measured figures are in docs/BENCHMARKS.md ("fast control path"). Free-running episodes are not
#: compared: MuJoCo's contact solver turns a 1e-14 difference into 1e-3 within a step now and then,
#: on either path, and from there two trajectories part.
STATE_TOL = 1e-9
#: Reward agreement at every step, states parted or not (measured: 4.2e-10 Lift, 8.8e-7 Can).
REWARD_TOL = 1e-5


@pytest.mark.parametrize("task", ["lift", "can"])
def test_torques_equal_robosuite_s_at_every_substep(task: str) -> None:
    """Drive robosuite's own substep loop and, from each substep's state, compare the torques."""
    env = make_env(task)
    try:
        env.reset(seed=3)
        rs = env.unwrapped.robosuite_env
        fast = env.unwrapped._fast
        fast._bind()
        ctrl = rs.robots[0].part_controllers["right"]
        rng = np.random.default_rng(0)
        worst, compared, stale_substeps = 0.0, 0, 0
        for step in range(40):
            action = rng.uniform(-1, 1, 7) if step % 2 else np.r_[rng.uniform(-0.3, 0.3, 6), 1.0]
            rs.timestep += 1
            for i in range(fast._substeps):
                rs.sim.step1()
                stale = not ctrl.new_update  # first step after a reset: the fast path asks robosuite
                rs._pre_action(action, policy_step=(i == 0))
                if i == 0:
                    fast._take_goal(ctrl)  # the goal this policy step set
                if stale:
                    stale_substeps += 1
                else:
                    ours = fast.arm_torques()  # from the state robosuite's torques came from
                    worst = max(worst, float(np.max(np.abs(ours - ctrl.torques))))
                    compared += 1
                rs.sim.step2()
                rs._update_observables()
            rs.cur_time += rs.control_timestep
        assert stale_substeps == 1 and compared == 40 * 25 - 1
        print(f"{task}: max |torque difference| over {compared} substeps: {worst:.3g}")
        assert worst <= 1e-9, worst
    finally:
        env.close()


def _lockstep(envs, seed: int, act, rng: np.random.Generator) -> tuple[np.ndarray, ...]:  # type: ignore[no-untyped-def]
    """One episode, step by step from one state: robosuite's path, the fast path, and robosuite's
    path again from that state with a 1e-14 nudge of every velocity (MuJoCo's own sensitivity).

    After each step the other two take the robosuite env's MuJoCo integration state (time, qpos,
    qvel, act, ctrl, warm start). Returns, per step, the largest state difference of the fast env
    and of the nudged env from the robosuite env, and the fast env's reward difference. Success
    must agree at every step; observations and rewards to rounding wherever the states agree.
    """
    import mujoco

    slow, fast, nudged = envs
    for env in envs:
        env.reset(seed=seed)
    model = slow.unwrapped.sim.model._model
    spec = mujoco.mjtState.mjSTATE_INTEGRATION
    buf = np.empty(mujoco.mj_stateSize(model, spec))
    qvel = slice(1 + model.nq, 1 + model.nq + model.nv)  # after time and qpos
    fast_diff, nudged_diff, reward_diff = [], [], []
    for t in range(slow.unwrapped.horizon):
        action = act(slow, t)
        ob_s, r_s, _, trunc, info_s = slow.step(action)
        ob_f, r_f, _, _, info_f = fast.step(action)
        nudged.step(action)
        state = slow.unwrapped.get_state()
        fast_diff.append(float(np.max(np.abs(fast.unwrapped.get_state() - state))))
        nudged_diff.append(float(np.max(np.abs(nudged.unwrapped.get_state() - state))))
        reward_diff.append(abs(r_f - r_s))
        assert info_f["is_success"] == info_s["is_success"], t  # at every step
        if fast_diff[-1] <= STATE_TOL:  # where the states agree, so do observations and rewards
            assert float(np.max(np.abs(ob_f - ob_s))) <= 1e-6, t
            assert reward_diff[-1] <= 1e-9, t
        mujoco.mj_getState(model, slow.unwrapped.sim.data._data, buf, spec)
        mujoco.mj_setState(model, fast.unwrapped.sim.data._data, buf, spec)
        buf[qvel] += rng.normal(0.0, 1e-14, model.nv)
        mujoco.mj_setState(model, nudged.unwrapped.sim.data._data, buf, spec)
        if trunc:
            break
    return np.asarray(fast_diff), np.asarray(nudged_diff), np.asarray(reward_diff)


@pytest.mark.slow
@pytest.mark.parametrize("task", ["lift", "can"])
def test_steps_agree_with_robosuite_s_path(task: str) -> None:
    """20 episodes x 256 steps (half random actions, half a scripted operator's), step by step.

    A step's state agrees with robosuite's to 1e-9 except where MuJoCo's contact solver is itself
    that sensitive: there robosuite's own path, from the same state nudged by 1e-14, parts as far.
    """
    envs = (make_env(task, fast=False), make_env(task, fast=True), make_env(task, fast=False))
    assert envs[1].unwrapped._fast is not None and envs[0].unwrapped._fast is None
    rng = np.random.default_rng(0)
    fast_diffs, nudged_diffs, reward_diffs = [], [], []
    try:
        for episode in range(20):
            if episode % 2 == 0:
                table = np.random.default_rng(episode).uniform(-1, 1, size=(256, 7))
                act = lambda env, t, table=table: table[t]  # noqa: E731
            else:
                op = PickOperator(ARM_SKILLS["okay"], np.random.default_rng(episode))
                act = lambda env, t, op=op: op.act(env.unwrapped)  # noqa: E731
            f, n, r = _lockstep(envs, 100 + episode, act, rng)
            fast_diffs.append(f)
            nudged_diffs.append(n)
            reward_diffs.append(r)
    finally:
        for env in envs:
            env.close()
    fast, nudged = np.concatenate(fast_diffs), np.concatenate(nudged_diffs)
    parted, parted_nudged = float(np.mean(fast > STATE_TOL)), float(np.mean(nudged > STATE_TOL))
    print(
        f"{task}: {len(fast)} steps; fast path: max {fast.max():.3g}, {parted:.2%} of steps > {STATE_TOL:g}; "
        f"robosuite nudged by 1e-14: max {nudged.max():.3g}, {parted_nudged:.2%}"
    )
    rewards = np.concatenate(reward_diffs)
    print(f"{task}: largest reward difference {rewards.max():.3g}")
    assert len(fast) == 20 * 256
    assert rewards.max() <= REWARD_TOL
    assert parted <= 2 * parted_nudged + 0.01
    assert fast.max() <= 3 * nudged.max() + STATE_TOL


def test_unsupported_settings_fall_back_with_a_warning() -> None:
    from phirl.tasks.robosuite_tasks import default_controller_config

    config = default_controller_config()
    config["body_parts"]["right"]["interpolation"] = "linear"
    with pytest.warns(UserWarning, match="interpolator on the arm controller"):
        env = make_env("lift", controller_configs=config)
    try:
        assert env.unwrapped._fast is None
        env.reset(seed=0)
        env.step(np.zeros(7))
    finally:
        env.close()
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # the default settings take the fast path, silently
        env = make_env("lift")
        assert env.unwrapped._fast is not None
        env.close()


@pytest.mark.parametrize("task", ["lift", "can"])
def test_fast_observation_and_checks_are_robosuite_s(task: str) -> None:
    """Along an operator's episode (reaching, grasping, lifting): the fast path's observation is
    robosuite's observables' (two forced passes) to the bit, and the id-based grasp and distance
    checks answer as robosuite's name-based ones, the grasp both ways at least once."""
    env = make_env(task)
    try:
        inner = env.unwrapped
        checks = inner.robosuite_env._check_grasp.__self__  # the FastChecks the fast path installed
        rs = inner.robosuite_env
        gripper = rs.robots[0].gripper
        target = rs.cube if task == "lift" else rs.objects[rs.object_id]
        env.reset(seed=5)
        op = PickOperator(ARM_SKILLS["better"], np.random.default_rng(0))
        grasped = set()
        for _ in range(120):
            obs, *_ = env.step(op.act(inner))
            np.testing.assert_array_equal(obs, inner._flat(inner._observe()))
            fast = checks.check_grasp(gripper, target)
            assert fast == checks.slow_check_grasp(gripper, target)
            grasped.add(fast)
            body = target.root_body
            assert checks.gripper_to_target(gripper, body, "body", True) == checks.slow_gripper_to_target(
                gripper, body, "body", True
            )
        assert grasped == {True, False}
    finally:
        env.close()


def test_the_arm_s_goal_is_robosuite_s_to_the_bit() -> None:
    """The fast policy substep's goal (no controller update) equals robosuite's set_goal's."""
    env = make_env("lift")
    try:
        env.reset(seed=2)
        inner = env.unwrapped
        fast = inner._fast
        robot = inner.robosuite_env.robots[0]
        arm = robot.part_controllers["right"]
        fast._bind()
        assert fast._goal_inputs is not None  # the compiled goal (phirl.tasks.fast_goal) is in use
        rng = np.random.default_rng(4)
        for _ in range(30):
            env.step(rng.uniform(-1, 1, 7))
            action = rng.uniform(-1.2, 1.2, 7)  # beyond the input range too: clipped
            inner.sim.step1()
            fast._set_goal(action)
            ours = (arm.goal_pos.copy(), arm.goal_ori.copy())
            arm.new_update = True
            robot.composite_controller.update_state()
            robot.composite_controller.set_goal(action)
            np.testing.assert_array_equal(ours[0], arm.goal_pos)
            np.testing.assert_array_equal(ours[1], arm.goal_ori)
            arm.new_update = True
    finally:
        env.close()


@pytest.mark.parametrize("task", ["lift", "can"])
def test_the_compiled_step_is_the_fast_path_s_to_the_bit(task: str) -> None:
    """The compiled goal and gripper command (phirl.tasks.fast_goal), on Lift the compiled reward,
    observation and success (fast_task), on PickPlaceCan the compiled staged reward and success
    with robosuite's memory of the bins (fast_pickplace), and the kinematics-only forward pass
    after a step,
    against the same fast physics with robosuite's transform_utils, gripper, reward, a full
    forward pass and the fast observer (``compiled=False``), from the same seed: states,
    observations, rewards and success equal to the bit at every step of an operator's episode
    (reaching, grasping, lifting; on PickPlaceCan on to hovering and the can in its bin, each
    stage of the staged reward; the operator reads the reference env, so the compiled one is
    stepped open loop and its forward pass stays deferred from step to step) and of a random one;
    and what the sim shows afterwards (every derived array, robomimic's observations) is what the
    full forward pass gives."""
    compiled, reference = make_env(task), make_env(task, compiled=False)
    derived = ("contact", "efc_force", "qfrc_constraint", "actuator_force", "cvel", "cacc", "cfrc_int")
    try:
        assert compiled.unwrapped._kernel is not None and reference.unwrapped._kernel is None
        for seed, skill in ((5, "better"), (6, None)):
            compiled.reset(seed=seed)
            reference.reset(seed=seed)
            if task == "can":  # the kernel, built at the first observation, left the bins as they were
                np.testing.assert_array_equal(
                    compiled.unwrapped._env.objects_in_bins, reference.unwrapped._env.objects_in_bins
                )
            op = PickOperator(ARM_SKILLS[skill], np.random.default_rng(0)) if skill else None
            rng = np.random.default_rng(seed)
            rewards, successes, worst, above_bin = [], [], 0.0, []
            for _ in range(200 if task == "can" else 160):  # the can is in its bin at step 165
                action = op.act(reference.unwrapped) if op else rng.uniform(-1, 1, 7)
                ob_c, r_c, _, trunc_c, info_c = compiled.step(action)
                ob_r, r_r, _, trunc_r, info_r = reference.step(action)
                assert compiled.unwrapped._forward_due and not reference.unwrapped._forward_due
                np.testing.assert_array_equal(compiled.unwrapped.get_state(), reference.unwrapped.get_state())
                np.testing.assert_array_equal(ob_c, ob_r)
                assert info_c == info_r and trunc_c == trunc_r
                if task == "can":  # state robosuite's reward and success keep
                    np.testing.assert_array_equal(
                        compiled.unwrapped._env.objects_in_bins, reference.unwrapped._env.objects_in_bins
                    )
                worst = max(worst, abs(r_c - r_r))
                if task == "can":  # the hover term's branch for an object above its bin
                    rs = reference.unwrapped._env
                    pos = rs.sim.data.body_xpos[rs.obj_body_id["Can"]]
                    target = rs.target_bin_placements[rs.object_to_id["can"]]
                    above_bin.append(
                        abs(pos[0] - target[0]) < rs.bin_size[0] / 4
                        and abs(pos[1] - target[1]) < rs.bin_size[1] / 4
                    )
                rewards.append(r_r)
                successes.append(info_r["is_success"])
            fast_c, fast_r = compiled.unwrapped._fast, reference.unwrapped._fast
            assert fast_c._goal_inputs is not None and fast_c._gripper_inputs  # the compiled ones ran
            assert fast_r._goal_inputs is None and not fast_r._gripper_inputs
            assert worst == 0.0, worst  # robosuite's arithmetic, the same bits
            data_c, data_r = compiled.unwrapped.sim.data._data, reference.unwrapped.sim.data._data
            assert data_c.ncon == data_r.ncon
            np.testing.assert_array_equal(data_c.contact.geom, data_r.contact.geom)
            for name in derived[1:]:
                np.testing.assert_array_equal(getattr(data_c, name), getattr(data_r, name), err_msg=name)
            obs_c, obs_r = compiled.unwrapped.obs_dict(), reference.unwrapped.obs_dict()
            assert obs_c.keys() == obs_r.keys()
            for key in obs_c:
                np.testing.assert_array_equal(obs_c[key], obs_r[key], err_msg=key)
            if op and task == "can":
                # grasped (0.35), lifted (0.35-0.5), hovering (0.5-0.7), then in its bin (1 and up)
                assert any(0.35 <= r < 0.5 for r in rewards) and any(0.5 < r < 0.7 for r in rewards)
                assert any(up and 0.5 < r < 1.0 for up, r in zip(above_bin, rewards, strict=True))
                assert any(successes) and max(rewards) >= 1.0, max(rewards)
            if op and task == "lift":
                # (rewards are scaled by 1 / 2.25: above 1 / 2.25 only with the grasp bonus, 1 lifted)
                assert any(successes) and any(1 / 2.25 < r < 1.0 for r in rewards) and max(rewards) == 1.0
    finally:
        compiled.close()
        reference.close()


def test_the_compiled_pickplace_reward_steps_aside_where_it_cannot_match(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """Where numba's dot product would round differently from numpy's, or the env is not a
    PickPlace, the compiled staged reward refuses to stand in: robosuite's reward, with a warning."""
    from phirl.tasks import fast_pickplace

    lift = make_env("lift")
    try:
        with pytest.raises(ValueError, match="does not compute Lift's reward"):
            fast_pickplace.PickPlaceKernel(lift.unwrapped._env, lift.unwrapped._fast_obs)
    finally:
        lift.close()
    monkeypatch.setattr(fast_pickplace, "_DOT_AGREES", False)
    with pytest.warns(UserWarning, match="dot product rounds differently"):
        can = make_env("can")
    plain = make_env("can", compiled=False)
    try:
        assert can.unwrapped._kernel is None
        can.reset(seed=3)
        plain.reset(seed=3)
        rng = np.random.default_rng(3)
        for _ in range(20):  # robosuite's reward: the same as the uncompiled env's, step by step
            action = rng.uniform(-1, 1, 7)
            _, reward, _, _, info = can.step(action)
            _, expected, _, _, info_plain = plain.step(action)
            assert reward == expected and info == info_plain
        assert 0.0 < reward < 0.1  # reaching only
    finally:
        can.close()
        plain.close()
