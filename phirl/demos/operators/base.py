"""What every scripted operator shares: skill-driven aim errors, hesitations, the done count."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Skill:
    """How one operator behaves; every probability is per step."""

    name: str
    #: Proportional gain from position error (in units of one full action) to action; above 1 an
    #: operator overshoots.
    gain: float
    #: Std of Gaussian noise added to the displacement command.
    noise: float
    #: Probability of starting a hesitation (a pause or a wander of a few steps).
    hesitate_prob: float
    #: Std (metres) of the operator's error in judging the object's centre, per attempt.
    aim_error: float
    #: Probability of opening the gripper while carrying (a drop).
    drop_prob: float
    #: Largest displacement command the operator gives (a careful operator moves slowly).
    speed: float


class ScriptedOperator:
    """Base of the scripted operators: a phase machine plus the human-like distortions.

    Subclasses implement ``act``: they call :meth:`_hesitation` first and count success steps in
    ``_held``.
    """

    #: Hesitations last 3 to ``HESITATE_MAX - 1`` steps; half of them wander with this std.
    HESITATE_MAX = 13
    WANDER_STD = 0.4

    def __init__(self, skill: Skill, rng: np.random.Generator, hold_steps: int = 5) -> None:
        self.skill = skill
        self.rng = rng
        self.hold_steps = hold_steps
        self.reset()

    def reset(self) -> None:
        """Forget the current attempt (call at the start of each demo)."""
        self.phase = "approach"
        self._aim = self._new_aim()
        self._hesitate = 0
        self._wander = np.zeros(3)
        self._close_steps = 0
        self._held = 0

    def _new_aim(self) -> np.ndarray:
        return self.rng.normal(0.0, self.skill.aim_error, size=3) * np.array([1.0, 1.0, 0.5])

    @property
    def done(self) -> bool:
        """True once the task's success has held for ``hold_steps`` steps."""
        return self._held >= self.hold_steps

    def _hesitation(self) -> np.ndarray | None:
        """The move to make while hesitating (a pause or a wander), or None when not hesitating.

        A hesitation that starts this step takes effect from the next one, so the operator still
        acts on this step as planned.
        """
        if self._hesitate > 0:
            self._hesitate -= 1
            return self._wander
        rng = self.rng
        if self.skill.hesitate_prob > 0 and rng.random() < self.skill.hesitate_prob:
            self._hesitate = int(rng.integers(3, self.HESITATE_MAX))
            self._wander = rng.normal(0.0, self.WANDER_STD, size=3) * (rng.random() < 0.5)
        return None
