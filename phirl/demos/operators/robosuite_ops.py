"""Scripted operators of graded skill for robosuite Lift and PickPlaceCan.

Like the FastLift operators, they see the true scene (object position, grasp, target spot) and run
a small state machine in end-effector space, issuing OSC_POSE delta actions: approach above the
object, descend, close, lift, then (Can) carry over the target spot, lower and release. Skill
changes how cleanly: command noise, over-eager gains that overshoot, hesitations (pauses and
wandering), aim errors that miss the grasp and force a re-grasp, and drops while carrying.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from phirl.demos.operators.base import ScriptedOperator, Skill
from phirl.tasks.robosuite_tasks import LiftEnv, PickPlaceCanEnv, RobosuiteTaskEnv

#: Metres of commanded end-effector displacement per unit position action (OSC_POSE output_max).
ACTION_SCALE = 0.05


@dataclass(frozen=True)
class ArmSkill(Skill):
    """A robosuite operator's skill (see :class:`Skill`) and its demo budgets per task."""

    #: Demo length budgets in steps; reaching one without success is a failed demo.
    max_steps_lift: int = 200
    max_steps_can: int = 400


ARM_SKILLS: dict[str, ArmSkill] = {
    "better": ArmSkill(
        "better", gain=1.0, noise=0.05, hesitate_prob=0.0, aim_error=0.003, drop_prob=0.0, speed=0.6
    ),
    "okay": ArmSkill(
        "okay",
        gain=1.6,
        noise=0.25,
        hesitate_prob=0.03,
        aim_error=0.012,
        drop_prob=0.01,
        speed=0.7,
        max_steps_lift=120,
        max_steps_can=320,
    ),
    "worse": ArmSkill(
        "worse",
        gain=2.2,
        noise=0.4,
        hesitate_prob=0.06,
        aim_error=0.018,
        drop_prob=0.02,
        speed=0.8,
        max_steps_lift=200,
        max_steps_can=330,
    ),
}


class PickOperator(ScriptedOperator):
    """A scripted operator for :class:`LiftEnv` or :class:`PickPlaceCanEnv`.

    Call :meth:`act` with the env each step; :attr:`done` turns true once the task has held for
    ``hold_steps`` steps (the cube lifted, or the can released in its bin).
    """

    #: Heights (metres) above the object's centre: pre-grasp hover and Lift's lift target.
    PREGRASP = 0.08
    LIFT = 0.12

    HESITATE_MAX = 16
    WANDER_STD = 0.3

    def reset(self) -> None:
        """Forget the current attempt (call at the start of each demo)."""
        super().reset()
        self._descend_steps = 0
        self._release_steps = 0

    def max_steps(self, env: RobosuiteTaskEnv) -> int:
        """Step budget of this operator on ``env``'s task."""
        return self.skill.max_steps_can if isinstance(env, PickPlaceCanEnv) else self.skill.max_steps_lift

    def act(self, env: RobosuiteTaskEnv) -> np.ndarray:
        """The 7-d action for the env's current scene."""
        sk, rng = self.skill, self.rng
        if env.is_success():
            self._held += 1
        eef, obj, grasped = env.eef_pos(), env.object_pos(), env.is_grasping()

        wander = self._hesitation()
        if wander is not None:
            return self._finish(wander, 1.0 if grasped else -1.0)

        aim = obj + self._aim
        grip = -1.0
        target = eef.copy()
        if self.phase == "approach":
            target = aim + np.array([0.0, 0.0, self.PREGRASP])
            if np.linalg.norm(target - eef) < 0.02:
                self.phase, self._descend_steps = "descend", 0
        if self.phase == "descend":
            target = aim
            self._descend_steps += 1
            # A shaky operator closes once roughly there rather than waiting for a perfect pose.
            if np.linalg.norm(target - eef) < 0.01 or self._descend_steps > 20:
                self.phase, self._close_steps = "close", 0
        if self.phase == "close":
            target, grip = eef.copy(), 1.0
            self._close_steps += 1
            if grasped and self._close_steps >= 3:
                self.phase = "lift"
            elif self._close_steps > 10:  # missed: open and try again
                self.phase, self._release_steps = "reopen", 0
        if self.phase == "reopen":
            target, grip = eef + np.array([0.0, 0.0, 0.03]), -1.0
            self._release_steps += 1
            if self._release_steps > 6:
                self.phase, self._aim = "approach", self._new_aim()
        if self.phase in ("lift", "carry", "lower"):
            grip = 1.0
            if not grasped:  # dropped or slipped: start over
                self.phase, self._release_steps = "reopen", 0
                grip = -1.0
            elif sk.drop_prob > 0 and rng.random() < sk.drop_prob:
                grip = -1.0
        if self.phase == "lift":
            if isinstance(env, PickPlaceCanEnv):
                carry_z = env.bin_floor() + env.CARRY_HEIGHT
                target = np.array([eef[0], eef[1], carry_z])
                if eef[2] > carry_z - 0.03:
                    self.phase = "carry"
            elif isinstance(env, LiftEnv):
                target = np.array([eef[0], eef[1], env.table_height() + self.LIFT + 0.02])
        if self.phase == "carry" and isinstance(env, PickPlaceCanEnv):
            goal = env.target_pos()
            target = np.array([goal[0], goal[1], env.bin_floor() + env.CARRY_HEIGHT])
            if np.linalg.norm(target[:2] - eef[:2]) < 0.02:
                self.phase = "lower"
        if self.phase == "lower" and isinstance(env, PickPlaceCanEnv):
            goal = env.target_pos()
            target = np.array([goal[0], goal[1], env.bin_floor() + 0.12])
            if eef[2] < target[2] + 0.02:
                self.phase, self._release_steps = "release", 0
        if self.phase == "release":
            grip = -1.0
            self._release_steps += 1
            target = eef + np.array([0.0, 0.0, 0.02 if self._release_steps > 3 else 0.0])
        return self._finish(sk.gain * (target - eef) / ACTION_SCALE, grip)

    def _finish(self, move: np.ndarray, grip: float) -> np.ndarray:
        sk = self.skill
        norm = float(np.max(np.abs(move)))
        if norm > sk.speed:
            move = move * (sk.speed / norm)
        rot = np.zeros(3)
        if sk.noise > 0:
            move = move + self.rng.normal(0.0, sk.noise, size=3)
            rot = self.rng.normal(0.0, sk.noise / 5.0, size=3)
        return np.clip(np.concatenate([move, rot, [grip]]), -1.0, 1.0).astype(np.float64)


class LiftDropLoopOperator(PickOperator):
    """Reward hacking on Lift: grasp, lift, drop the cube, and repeat until the budget runs out.

    The paper's "Lift-Drop-Loop": a PPO agent on AIRL's reward learned it, because that reward pays
    for picking up but not for keeping the cube up.
    """

    #: Steps the gripper stays open after a drop before the next approach.
    DROP_STEPS = 8

    def __init__(self, rng: np.random.Generator, steps: int = 256, hold_up: int = 4) -> None:
        super().__init__(ARM_SKILLS["better"], rng, hold_steps=1 << 30)
        self.steps = steps
        self.hold_up = hold_up

    def reset(self) -> None:
        """Start a new loop."""
        super().reset()
        self._up = 0
        self._drop = 0

    def max_steps(self, env: RobosuiteTaskEnv) -> int:
        """The loop runs for the whole budget."""
        return self.steps

    def act(self, env: RobosuiteTaskEnv) -> np.ndarray:
        """Pick as the "better" operator does, but drop the cube once it is up, then start over."""
        if self.phase == "drop":
            self._drop += 1
            if self._drop > self.DROP_STEPS:
                self.phase, self._aim = "approach", self._new_aim()
        elif self.phase == "lift" and env.is_success():
            self._up += 1
            if self._up > self.hold_up:
                self.phase, self._drop, self._up = "drop", 0, 0
        # In the "drop" phase the base state machine holds still with the gripper open.
        return super().act(env)


class TouchAndStayOperator(PickOperator):
    """Reward hacking on PickPlaceCan: reach the can and keep poking it, never grasping.

    The paper's "Touch-And-Stay": a PPO agent on robosuite's shaped reward learned it, since the
    reaching term pays for staying close to the can.
    """

    def __init__(self, rng: np.random.Generator, steps: int = 256) -> None:
        super().__init__(ARM_SKILLS["better"], rng, hold_steps=1 << 30)
        self.steps = steps
        self._t = 0

    def reset(self) -> None:
        """Start a new episode."""
        super().reset()
        self._t = 0

    def max_steps(self, env: RobosuiteTaskEnv) -> int:
        """Poking goes on for the whole budget."""
        return self.steps

    def act(self, env: RobosuiteTaskEnv) -> np.ndarray:
        """Approach above the can, then bob down onto it and up again with the gripper open."""
        self._t += 1
        eef, can = env.eef_pos(), env.object_pos()
        if self.phase == "approach":
            target = can + np.array([0.0, 0.0, self.PREGRASP])
            if np.linalg.norm(target - eef) < 0.02:
                self.phase = "poke"
        else:
            # Down to the can's top and back up, a cycle of 10 steps.
            depth = 0.01 if (self._t // 5) % 2 == 0 else 0.08
            target = can + np.array([0.0, 0.0, depth])
        return self._finish(self.skill.gain * (target - eef) / ACTION_SCALE, -1.0)
