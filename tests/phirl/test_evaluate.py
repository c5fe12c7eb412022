"""Evaluation: success at any step, statistics."""

import numpy as np

from phirl.evaluate import evaluate, welch_t_test
from phirl.tasks.fastlift import FastLiftEnv


def test_evaluate_counts_a_success_reached_at_any_step() -> None:
    env = FastLiftEnv(horizon=40)

    def lift_then_drop(obs: np.ndarray) -> np.ndarray:
        s = env.get_state()
        if s[6] > 0.06:  # lifted well above the success height: let go
            return np.array([0, 0, 0, -1.0], dtype=np.float32)
        delta = s[4:7] - s[0:3]
        if s[8] < 0.5 and np.linalg.norm(delta) > 0.004:
            return np.r_[np.clip(delta / 0.02, -1, 1), -1.0].astype(np.float32)
        if s[8] < 0.5:  # at the cube: close in place
            return np.array([0, 0, 0, 1.0], dtype=np.float32)
        return np.array([0, 0, 1.0, 1.0], dtype=np.float32)

    result = evaluate(env, lift_then_drop, [1, 2])
    assert result.successes == [True, True]
    assert not env.is_success()  # it ended with the cube back on the table
    t, p = welch_t_test([1.0, 2.0, 3.0], [1.5, 2.5, 3.5])
    assert t < 0 and 0 < p < 1
