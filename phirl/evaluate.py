"""Evaluation: a deterministic policy on a separate env, env return and success, on held-out seeds.

Every scene an episode starts in is fixed by its env seed, so the seeds say what a number measures.
Three sets of seeds must stay apart:

* the demos' reset seeds (``Demo.reset_seed``: ``phirl demos generate --seed S`` resets demo ``i``
  with ``S + i``), the scenes the reward was learned from;
* the selection seeds, ``SELECTION_FIRST_SEED ..``: in-training evaluations, on which
  ``keep_best`` picks a policy;
* the final seeds, ``FINAL_FIRST_SEED ..``: the final evaluation, the number a run reports.

:func:`check_seeds` refuses evaluation seeds that overlap either of the others
(:class:`SeedOverlapError`); training, ``phirl evaluate``, experiments and the service call it
before anything runs.
"""

from __future__ import annotations

import json
import warnings
from collections.abc import Callable, Iterable, Sequence
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

if TYPE_CHECKING:
    import gymnasium as gym

    from phirl.common.vec_env import EpisodePool

#: First env seed of the in-training evaluations (``keep_best`` selects a policy on them).
SELECTION_FIRST_SEED = 1_000_000_000
#: First env seed of the final evaluation (``summary.json``, ``phirl evaluate``).
FINAL_FIRST_SEED = 2_000_000_000
#: Episodes of each in-training evaluation unless configured (``TrainConfig.eval_episodes_during``).
SELECTION_EPISODES = 20


class UnrecordedSeedsWarning(UserWarning):
    """The demos do not say which env seeds they were reset with, so no overlap can be checked."""


class SeedOverlapError(ValueError):
    """Evaluation seeds that overlap the demos' reset seeds, or final seeds that overlap selection ones."""


def seed_range(first: int, count: int) -> range:
    """Env seeds ``first .. first + count - 1``."""
    return range(int(first), int(first) + max(0, int(count)))


def _span(seeds: Sequence[int]) -> str:
    """``1..100`` for a run of consecutive seeds, else ``lowest..highest (n seeds)``."""
    values = sorted(set(seeds))
    if not values:
        return "(none)"
    lo, hi = values[0], values[-1]
    text = str(lo) if lo == hi else f"{lo}..{hi}"
    return text if hi - lo + 1 == len(values) else f"{text} ({len(values)} seeds)"


def _overlap(seeds: Sequence[int], others: Iterable[int]) -> list[int]:
    """The seeds of ``others`` that are also in ``seeds``, sorted, each once."""
    if isinstance(seeds, range) and seeds.step == 1:
        return sorted({int(s) for s in others if int(s) in seeds})
    inside = {int(s) for s in seeds}
    return sorted({int(s) for s in others if int(s) in inside})


def _some(seeds: list[int], shown: int = 3) -> str:
    return "(" + ", ".join(map(str, seeds[:shown])) + (", ...)" if len(seeds) > shown else ")")


def check_seeds(
    eval_seeds: Sequence[int],
    demo_seeds: Iterable[int] | None,
    selection_seeds: Sequence[int] | None = None,
) -> None:
    """Refuse evaluation seeds that would start episodes in the demos' scenes or reuse selection ones.

    ``eval_seeds`` are the final evaluation's env seeds, ``demo_seeds`` the dataset's reset seeds
    (None: not recorded, e.g. an imported robomimic file; nothing to check them against) and
    ``selection_seeds`` the in-training evaluations' (``keep_best`` selects on them), checked
    against the demos and against ``eval_seeds``. Raises :class:`SeedOverlapError` naming the
    overlap and the defaults to use instead.
    """
    demos = None if demo_seeds is None else [int(s) for s in demo_seeds]
    checks: list[tuple[str, Sequence[int], str, int]] = [
        ("evaluation", eval_seeds, "evaluation would start in demonstrations' scenes", FINAL_FIRST_SEED)
    ]
    if selection_seeds is not None:
        checks.append(
            (
                "selection",
                selection_seeds,
                "keep_best would select the policy in demonstrations' scenes",
                SELECTION_FIRST_SEED,
            )
        )
    if demos:
        for what, seeds, why, default in checks:
            common = _overlap(seeds, demos)
            if common:
                raise SeedOverlapError(
                    f"{what} seeds {_span(seeds)} overlap {len(common)} demo reset seeds {_some(common)}: "
                    f"{why}; choose seeds from {default} (the default)"
                )
    if selection_seeds is not None:
        common = _overlap(eval_seeds, selection_seeds)
        if common:
            raise SeedOverlapError(
                f"evaluation seeds {_span(eval_seeds)} overlap {len(common)} selection seeds "
                f"{_some(common)}: the final evaluation would reuse the scenes keep_best selects the "
                f"policy on; choose disjoint seeds (the defaults: selection from {SELECTION_FIRST_SEED}, "
                f"evaluation from {FINAL_FIRST_SEED})"
            )


@dataclass
class EvalResult:
    """Per-episode env returns and successes, with their summaries."""

    returns: list[float]
    successes: list[bool]
    #: The env seed of each episode, in order (None: not recorded).
    seeds: list[int] | None = None

    @property
    def mean_return(self) -> float:
        """Mean env return."""
        return float(np.mean(self.returns))

    @property
    def std_return(self) -> float:
        """Sample standard deviation of the env return (ddof=1); 0.0 with a single episode."""
        if len(self.returns) < 2:
            return 0.0
        return float(np.std(self.returns, ddof=1))

    @property
    def success_rate(self) -> float:
        """Fraction of episodes in which the env's success check held at some step."""
        return float(np.mean(self.successes))

    def summary(self) -> dict[str, float | int]:
        """Mean, std, success rate and episode count."""
        return {
            "eval_return": self.mean_return,
            "eval_return_std": self.std_return,
            "eval_success": self.success_rate,
            "eval_episodes": len(self.returns),
        }

    def to_dict(self) -> dict[str, object]:
        """Everything, for JSON."""
        return {**asdict(self), **self.summary()}


Policy = Callable[[np.ndarray], np.ndarray]


def evaluate(
    env: gym.Env, policy: Policy, seeds: Sequence[int], on_episode: Callable[[int], None] | None = None
) -> EvalResult:
    """Run one episode per seed (``reset(seed=s)``) and record return and success.

    An episode succeeds if ``info["is_success"]`` was true at any step, robomimic's rollout
    convention (it stops a rollout at the first success); the return still runs to the horizon, as
    the paper reports it.
    """
    returns, successes, used = [], [], []
    for seed in seeds:
        used.append(int(seed))
        obs, _ = env.reset(seed=int(seed))
        total, done, ever = 0.0, False, False
        while not done:
            obs, reward, terminated, truncated, info = env.step(policy(obs))
            total += float(reward)
            ever = ever or bool(info.get("is_success", False))
            done = terminated or truncated
        returns.append(total)
        successes.append(ever)
        if on_episode is not None:
            on_episode(len(returns))
    return EvalResult(returns, successes, used)


def evaluate_in_pool(
    pool: EpisodePool, policy: Policy, seeds: Sequence[int], on_episode: Callable[[int], None] | None = None
) -> EvalResult:
    """:func:`evaluate` with the episodes spread over a :class:`~phirl.common.vec_env.EpisodePool`.

    Each episode is the same as on one env (one seed, one observation at a time); results are in
    the order of ``seeds``.
    """
    played = pool.run(policy, [int(s) for s in seeds], on_episode=on_episode)
    return EvalResult([r for r, _ in played], [s for _, s in played], [int(s) for s in seeds])


def evaluate_in_workers(
    pool: EpisodePool,
    params: dict[str, np.ndarray],
    seeds: Sequence[int],
    on_episode: Callable[[int], None] | None = None,
) -> EvalResult:
    """:func:`evaluate_in_pool` with each episode played inside a pool process.

    The policy acts there as a NumPy copy (``params``: :func:`phirl.common.collector.policy_params`;
    see :meth:`~phirl.common.vec_env.EpisodePool.run_in_workers`), with no pipe round trip per step.
    """
    played = pool.run_in_workers(params, [int(s) for s in seeds], on_episode=on_episode)
    return EvalResult([r for r, _ in played], [s for _, s in played], [int(s) for s in seeds])


#: The policies a training run leaves: the last one, and the best in-training one (``keep_best``).
POLICY_FILES = {"final": "policy.zip", "best": "policy_best.zip"}


def run_eval_seeds(run_dir: str | Path, episodes: int, first_seed: int | None = None) -> range:
    """The env seeds :func:`evaluate_run` uses for a run, checked; reads only its config and attributes.

    ``first_seed`` None means the run's own final seeds (its config's ``eval_first_seed``;
    :data:`FINAL_FIRST_SEED` for configs written before it existed). The seeds are checked against
    the reset seeds of the run's demos and its in-training (selection) seeds; raises
    :class:`SeedOverlapError` on any overlap. A dataset that does not record its reset seeds
    (imported robomimic files) cannot be checked: that is warned about, not refused.
    """
    from phirl.demos.hdf5 import read_reset_seeds

    run_dir = Path(run_dir)
    path = run_dir / "config.json"
    if not path.is_file():
        raise FileNotFoundError(f"{run_dir} has no config.json (not a finished training run?)")
    config = json.loads(path.read_text())
    if first_seed is None:
        first_seed = int(config.get("eval_first_seed", FINAL_FIRST_SEED))
    if first_seed < 0:
        raise ValueError(f"first_seed must be >= 0, got {first_seed}")
    seeds = seed_range(first_seed, episodes)
    # Runs written before selection seeds existed evaluated during training on seeds 1..n.
    selection = None
    if config.get("eval_every", 0) or config.get("bc_epochs", 0):
        selection = seed_range(
            int(config.get("selection_first_seed", 1)),
            int(config.get("eval_episodes_during", SELECTION_EPISODES)),
        )
    demo_seeds = read_reset_seeds(config["demos"])
    if demo_seeds is None:
        warnings.warn(
            f"{config['demos']} does not record its demos' reset seeds: cannot check that evaluation "
            f"seeds {_span(seeds)} start in scenes no demo was recorded in",
            UnrecordedSeedsWarning,
            stacklevel=2,
        )
    check_seeds(seeds, demo_seeds)
    # Only against the final seeds: an old run whose selection seeds were demos' is still evaluable.
    check_seeds(seeds, None, selection)
    return seeds


def _sb3_policy(model: Any) -> Policy:
    """SB3's deterministic ``predict``."""
    return lambda obs: model.predict(obs, deterministic=True)[0]


def _numpy_policy(model: Any) -> Policy:
    """The NumPy copy of the policy a worker-collector run evaluated with.

    The Gaussian's mean, clipped: the same copy gives that run's numbers again, where torch's
    ``predict`` differs in float32 rounding.
    """
    from phirl.common.collector import NumpyPolicy, policy_params

    copy = NumpyPolicy(policy_params(model.policy))
    low, high = model.action_space.low, model.action_space.high
    return lambda obs: np.clip(copy.mean(np.asarray(obs, dtype=np.float32)[None])[0], low, high)


def _missing(run_dir: Path, needed: Path, policy: str) -> str:
    """Why ``needed`` is not in ``run_dir``: a finished run that kept no best policy says why."""
    cfg_file, summary_file = run_dir / "config.json", run_dir / "summary.json"
    if (
        policy == "best"
        and needed.name == POLICY_FILES["best"]
        and cfg_file.is_file()
        and summary_file.is_file()
    ):
        config = json.loads(cfg_file.read_text())
        rounds = json.loads(summary_file.read_text()).get("rounds")
        every, keep_best = config.get("eval_every", 0), config.get("keep_best", True)
        if not keep_best or not every:
            why = "keep_best is off" if not keep_best else "eval_every is 0"
            return f"{run_dir} has no {needed.name}: the run kept no best policy ({why}); use --policy final"
        if rounds is not None and rounds < every:
            return (
                f"{run_dir} has no {needed.name}: the run ended after {rounds} round(s), before its first "
                f"in-training evaluation (every {every} rounds); use --policy final"
            )
    return f"{run_dir} has no {needed.name} (not a finished training run?)"


def evaluate_run(
    run_dir: str | Path,
    episodes: int = 100,
    policy: str = "final",
    first_seed: int | None = None,
    on_episode: Callable[[int], None] | None = None,
) -> EvalResult:
    """Evaluate a policy of a finished training run (a ``phirl train`` folder) on a fresh env.

    The env is the run's task with the dataset's env kwargs under the run's overrides, exactly as
    in training; episodes use env seeds ``first_seed .. first_seed + episodes - 1``, by default
    (None) the run's own final seeds (``eval_first_seed`` of its config), checked by
    :func:`run_eval_seeds` (:class:`SeedOverlapError` when they overlap the demos' reset seeds or
    the run's selection seeds). The policy acts as it did in the run's own evaluations: SB3's
    ``predict``, or for a run whose summary names a worker collector, the NumPy copy it evaluated
    with, so the run's numbers come back exactly. Raises ``FileNotFoundError`` naming what is
    missing when the folder is not a finished run.
    """
    from stable_baselines3 import PPO, SAC

    from phirl.demos.hdf5 import read_dataset
    from phirl.tasks import make_env

    run_dir = Path(run_dir)
    if policy not in POLICY_FILES:
        raise ValueError(f"policy must be one of {sorted(POLICY_FILES)}, got {policy!r}")
    path = run_dir / POLICY_FILES[policy]
    for needed in (path, run_dir / "config.json"):
        if not needed.is_file():
            raise FileNotFoundError(_missing(run_dir, needed, policy))
    seeds = run_eval_seeds(run_dir, episodes, first_seed)
    config = json.loads((run_dir / "config.json").read_text())
    dataset = read_dataset(config["demos"], load_obs=False)
    env_kwargs = {**dataset.env_args.get("env_kwargs", {}), **config.get("env_kwargs", {})}
    # The run's generator (``TrainConfig.learner``; runs from before SAC existed are PPO's).
    model = (SAC if config.get("learner", "ppo") == "sac" else PPO).load(path, device="cpu")
    summary_file = run_dir / "summary.json"
    collector = json.loads(summary_file.read_text()).get("collector") if summary_file.is_file() else None
    act = _numpy_policy(model) if collector in ("workers", "async") else _sb3_policy(model)
    env = make_env(config["task"], **env_kwargs)
    try:
        return evaluate(env, act, seeds, on_episode=on_episode)
    finally:
        env.close()
