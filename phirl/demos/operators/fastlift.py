"""Scripted FastLift operators of graded skill ("better", "okay", "worse").

An operator sees the true state (as a person sees the scene) and runs a small state machine:
approach above the cube, descend, close, lift, hold. Skill changes how cleanly it does so: command
noise, over-eager gains that overshoot, hesitations (pauses and wandering), aim errors that miss
the grasp and force a re-grasp, and drops while lifting. A demo ends once the cube has been held
above the success height for ``hold_steps`` steps, or fails at ``max_steps``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from phirl.demos.operators.base import ScriptedOperator, Skill
from phirl.tasks import fastlift as fl


@dataclass(frozen=True)
class SkillProfile(Skill):
    """A FastLift operator's skill (see :class:`Skill`) and its demo budget."""

    #: Demo length budget in steps; reaching it without success is a failed demo.
    max_steps: int = 100


SKILLS: dict[str, SkillProfile] = {
    "better": SkillProfile(
        "better",
        gain=1.0,
        noise=0.05,
        hesitate_prob=0.0,
        aim_error=0.004,
        drop_prob=0.0,
        max_steps=100,
        speed=0.3,
    ),
    "okay": SkillProfile(
        "okay",
        gain=1.6,
        noise=0.25,
        hesitate_prob=0.04,
        aim_error=0.015,
        drop_prob=0.04,
        max_steps=100,
        speed=0.45,
    ),
    "worse": SkillProfile(
        "worse",
        gain=2.0,
        noise=0.45,
        hesitate_prob=0.08,
        aim_error=0.02,
        drop_prob=0.06,
        max_steps=100,
        speed=0.55,
    ),
}


class FastLiftOperator(ScriptedOperator):
    """A scripted operator for ``FastLiftEnv``; call :meth:`act` with the env's state each step."""

    def __init__(
        self,
        skill: SkillProfile,
        rng: np.random.Generator,
        hold_steps: int = 5,
        pregrasp_height: float = 0.06,
    ) -> None:
        self.pregrasp_height = pregrasp_height
        super().__init__(skill, rng, hold_steps)

    def act(self, state: np.ndarray) -> np.ndarray:
        """The action (4-d, in [-1, 1]) for the given FastLift state."""
        sk, rng = self.skill, self.rng
        eef, ap, cube, grasped = state[0:3], state[3], state[4:7], state[8] > 0.5
        if cube[2] > fl.SUCCESS_HEIGHT and grasped:
            self._held += 1

        wander = self._hesitation()
        if wander is not None:
            return self._finish(wander, 1.0 if grasped else -1.0, noise=sk.noise)

        target_aim = cube + self._aim
        grip = -1.0
        if self.phase == "approach":
            target = target_aim + np.array([0.0, 0.0, self.pregrasp_height])
            if np.linalg.norm(target - eef) < 0.015:
                self.phase = "descend"
        if self.phase == "descend":
            target = target_aim
            if np.linalg.norm(target - eef) < 0.006:
                self.phase = "close"
                self._close_steps = 0
        if self.phase == "close":
            target = eef.copy()
            grip = 1.0
            self._close_steps += 1
            if grasped:
                self.phase = "lift"
            elif ap <= 0.0 + 1e-9 and self._close_steps > 4:  # missed: open and try again
                self.phase = "reopen"
        if self.phase == "reopen":
            target = eef + np.array([0.0, 0.0, 0.02])
            grip = -1.0
            if ap >= 1.0:
                self.phase = "approach"
                self._aim = self._new_aim()
        if self.phase == "lift":
            target = np.array([eef[0], eef[1], 0.12])
            grip = 1.0
            if not grasped:  # dropped (or slipped): start over
                self.phase = "reopen"
            elif sk.drop_prob > 0 and rng.random() < sk.drop_prob:
                grip = -1.0
        move = sk.gain * (target - eef) / fl.MAX_STEP
        norm = float(np.max(np.abs(move)))
        if norm > sk.speed:
            move = move * (sk.speed / norm)
        return self._finish(move, grip, noise=sk.noise)

    def _finish(self, move: np.ndarray, grip: float, noise: float) -> np.ndarray:
        move = move + self.rng.normal(0.0, noise, size=3) if noise > 0 else move
        return np.clip(np.array([move[0], move[1], move[2], grip], dtype=np.float32), -1.0, 1.0)
