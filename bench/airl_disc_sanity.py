"""Can AIRL's discriminator tell the expert from the expert? (a diagnostic for the fast task)

    python bench/airl_disc_sanity.py [--demos 50] [--updates 400] [--grad-penalty 0]

Trains phirl's discriminator (log pi fixed at 0) on demos from a file-like dataset of the
"better" operator against fresh rollouts of the *same* operator through ``env.step``, and reports
accuracy on the training samples and on held-out samples of both. A data pipeline bug shows as
held-out accuracy well above 0.5; memorisation shows as training accuracy climbing while held-out
stays near 0.5.
"""

from __future__ import annotations

import argparse

import numpy as np
import torch


def rollouts(num: int, seed: int):
    from phirl.common.types import Transitions
    from phirl.demos.operators.fastlift import SKILLS, FastLiftOperator
    from phirl.tasks.fastlift import FastLiftEnv

    env = FastLiftEnv()
    op = FastLiftOperator(SKILLS["better"], np.random.default_rng(seed))
    obs_l, act_l, nxt_l = [], [], []
    for ep in range(num):
        obs, _ = env.reset(seed=seed * 10_000 + ep)
        op.reset()
        for _ in range(100):
            action = op.act(env.get_state())
            if op.done:
                break
            nxt, *_ = env.step(action)
            obs_l.append(obs)
            act_l.append(action)
            nxt_l.append(nxt)
            obs = nxt
    n = len(obs_l)
    return Transitions(
        np.array(obs_l, np.float32),
        np.array(act_l, np.float32),
        np.array(nxt_l, np.float32),
        np.zeros(n, np.float32),
    )


def accuracy(airl, expert, gen) -> float:
    zero = torch.zeros(1)
    with torch.no_grad():
        e = airl.disc_logits(expert, zero) > 0
        g = airl.disc_logits(gen, zero) < 0
    return 0.5 * (e.float().mean().item() + g.float().mean().item())


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--demos", type=int, default=50)
    ap.add_argument("--updates", type=int, default=400)
    ap.add_argument("--grad-penalty", type=float, default=0.0)
    ap.add_argument("--weight-decay", type=float, default=0.0)
    args = ap.parse_args()
    from phirl.algos.airl import AIRL, AIRLConfig
    from phirl.demos.generate import generate_fastlift
    from phirl.rewards.net import RewardNet
    from phirl.tasks.fastlift import OBS_KEYS
    from phirl.train import demo_frames, expert_transitions

    def expert_set(seed: int):
        ds = generate_fastlift("ph", args.demos, seed=seed)
        return expert_transitions(ds, demo_frames(ds, OBS_KEYS), False)

    expert, expert_held = expert_set(0), expert_set(1)
    gen, gen_held = rollouts(args.demos, 2), rollouts(args.demos, 3)
    net = RewardNet(expert.obs.shape[1], gamma=0.99, hidden=(64, 64))
    net.fit_normalizer(expert.obs)
    cfg = AIRLConfig(grad_penalty=args.grad_penalty, weight_decay=args.weight_decay)
    airl = AIRL(net, expert, cfg, seed=0)
    print(f"expert {len(expert)} transitions, generator {len(gen)}")
    print("updates  train_acc  heldout_acc")
    for i in range(args.updates + 1):
        if i % 50 == 0:
            print(
                f"{i:7d}  {accuracy(airl, expert, gen):9.3f}  {accuracy(airl, expert_held, gen_held):11.3f}"
            )
        airl.update(gen, lambda o, a: torch.zeros(len(o)))


if __name__ == "__main__":
    main()
