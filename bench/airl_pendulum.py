"""phirl's AIRL against imitation's AIRL (the reference) on Pendulum-v1, side by side.

Same expert demos (50 episodes of an rl-zoo-tuned PPO expert), state-only reward, 4 envs, the same
PPO settings, 300k steps, seeds 0..2; evaluation: deterministic policy, 50 episodes from env seed
2,000,000,000 (the demos reset at 1000..).

    python bench/airl_pendulum.py --imitation-python /path/to/venv/bin/python [--steps 300000]
    python bench/airl_pendulum.py --seeds 5 --form f-minus-logpi     # phirl only, one AIRL form

``--form`` picks how the policy's entropy enters AIRL (issue 14, docs/BENCHMARKS.md "Protocol
decisions"): ``f-noent`` (PPO on f, no entropy anywhere for the policy, the discriminator's logit
f - log pi: the old default), ``f-minus-logpi`` (PPO on log D - log(1 - D) = f - log pi, Fu et
al.), ``f-entbonus`` (PPO on f with an entropy bonus, ``--ent-coef``), ``f-nopolicyterm`` (logit
f alone, PPO on f).

The imitation venv needs ``imitation==1.0.1 stable-baselines3==2.2.1 torch``; without it only
phirl's side runs. Prints a table and writes ``bench/out/airl_pendulum.json``.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from pendulum_common import PPO_KWARGS, train_expert, write_demos

OUT = Path(__file__).resolve().parent / "out"


#: --form -> (entropy_in_reward, disc_policy_term, uses the entropy bonus)
FORMS = {
    "f-noent": (False, True, False),
    "f-minus-logpi": (True, True, False),
    "f-entbonus": (False, True, True),
    "f-nopolicyterm": (False, False, False),
}


def run_phirl(
    demos: str,
    seed: int,
    steps: int,
    hidden: tuple[int, ...],
    disc_batch: int,
    form: str,
    ent_coef: float,
) -> dict:
    import torch

    from phirl.algos.airl import AIRLConfig
    from phirl.evaluate import evaluate
    from phirl.tasks import make_env
    from phirl.train import PPOConfig, TrainConfig, Trainer

    torch.set_num_threads(1)
    entropy, policy_term, bonus = FORMS[form]
    ppo = {k: v for k, v in PPO_KWARGS.items() if k not in ("gamma",)}
    ppo["ent_coef"] = ent_coef if bonus else 0.0
    cfg = TrainConfig(
        algo="airl",
        task="Pendulum-v1",
        demos=demos,
        total_steps=steps,
        seed=seed,
        n_envs=4,
        gamma=PPO_KWARGS["gamma"],
        ppo=PPOConfig(batch_size=64, log_std_init=0.0, **ppo),
        airl=AIRLConfig(
            disc_lr=1e-3,
            disc_updates_per_round=4,
            disc_batch_size=disc_batch,
            hidden=hidden,
            entropy_in_reward=entropy,
            disc_policy_term=policy_term,
        ),
        eval_every=0,
        eval_episodes=1,
        checkpoint_every=0,
    )
    trainer = Trainer(cfg, OUT / f"phirl_airl_pendulum_{form}_s{seed}")
    t0 = time.perf_counter()
    trainer.run()
    wall = time.perf_counter() - t0
    res = evaluate(
        make_env("Pendulum-v1"), trainer.policy_fn(), range(2_000_000_000, 2_000_000_050)
    )  # disjoint from the demos (1000..)
    return {
        "impl": "phirl",
        "form": form,
        "seed": seed,
        "eval_return": res.mean_return,
        "eval_return_std": res.std_return,
        "wall_s": wall,
        "steps_per_s": steps / wall,
    }


def run_imitation(python: str, npz: str, seed: int, steps: int) -> dict:
    ppo = dict(PPO_KWARGS, batch_size=64)
    gamma = ppo["gamma"]
    out = subprocess.run(
        [
            python,
            str(Path(__file__).with_name("imitation_airl_pendulum.py")),
            npz,
            str(seed),
            str(steps),
            str(gamma),
            json.dumps(ppo),
        ],
        capture_output=True,
        text=True,
        check=True,
    )
    return json.loads(out.stdout.strip().splitlines()[-1])


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--imitation-python", default=None)
    ap.add_argument("--steps", type=int, default=300_000)
    ap.add_argument("--seeds", type=int, default=3)
    ap.add_argument("--hidden", type=int, nargs="+", default=[64, 64], help="phirl's g and h widths")
    ap.add_argument("--disc-batch", type=int, default=2048, help="phirl's discriminator batch (both halves)")
    ap.add_argument("--form", choices=sorted(FORMS), default="f-noent", help="how entropy enters AIRL")
    ap.add_argument("--ent-coef", type=float, default=0.01, help="PPO's entropy bonus for --form f-entbonus")
    args = ap.parse_args()
    OUT.mkdir(exist_ok=True)
    expert = train_expert(OUT)
    demos, expert_return = write_demos(expert, OUT)
    from phirl.demos.hdf5 import read_dataset

    ds = read_dataset(demos)
    npz = OUT / "pendulum_expert.npz"
    arrays = {"n": len(ds.demos)}
    for i, d in enumerate(ds.demos):
        arrays.update({f"obs_{i}": d.obs["obs"], f"acts_{i}": d.actions, f"next_{i}": d.next_obs["obs"]})
    np.savez(npz, **arrays)
    jobs = []
    with ProcessPoolExecutor(max_workers=2) as pool:
        for seed in range(args.seeds):
            jobs.append(
                pool.submit(
                    run_phirl,
                    str(demos),
                    seed,
                    args.steps,
                    tuple(args.hidden),
                    args.disc_batch,
                    args.form,
                    args.ent_coef,
                )
            )
            if args.imitation_python:
                jobs.append(pool.submit(run_imitation, args.imitation_python, str(npz), seed, args.steps))
        results = [j.result() for j in jobs]
    print(f"expert return {expert_return:.1f}")
    print(f"{'impl':10s} {'seed':>4s} {'return':>9s} {'std':>7s} {'steps/s':>8s}")
    for r in results:
        print(
            f"{r['impl']:10s} {r['seed']:4d} {r['eval_return']:9.1f} {r['eval_return_std']:7.1f} "
            f"{r['steps_per_s']:8.0f}"
        )
    (OUT / f"airl_pendulum_{args.form}.json").write_text(
        json.dumps({"expert_return": expert_return, "runs": results}, indent=2)
    )


if __name__ == "__main__":
    main()
