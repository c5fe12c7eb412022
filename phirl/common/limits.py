"""Bounds on a run's work that the service checks at submit, light to import (no torch)."""

from __future__ import annotations

#: Most transitions one round may collect (``n_envs * ppo.n_steps``). It bounds a run's memory:
#: an estimated 1 KB per transition of Lift's (PPO's rollout buffer, the recorder's copy, the reward
#: learner's batches), so 128 MiB a round; the service refused nothing below 16.7M (about 13 GB).
MAX_ROUND_TRANSITIONS = 1 << 17


def check_round_size(n_envs: int, n_steps: int) -> None:
    """Raise ``ValueError`` when a round of ``n_envs x n_steps`` exceeds :data:`MAX_ROUND_TRANSITIONS`."""
    if n_envs * n_steps > MAX_ROUND_TRANSITIONS:
        raise ValueError(
            f"n_envs x ppo.n_steps = {n_envs} x {n_steps} = {n_envs * n_steps:,} transitions a round: "
            f"at most {MAX_ROUND_TRANSITIONS:,} (fewer envs or steps per round)"
        )


__all__ = ["MAX_ROUND_TRANSITIONS", "check_round_size"]
