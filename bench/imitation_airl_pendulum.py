"""imitation's AIRL on Pendulum-v1 (run inside a venv with imitation 1.0.1 / SB3 2.2.1).

Called by ``airl_pendulum.py``; reads the expert demos from an .npz, prints one JSON line.
"""

import json
import sys
import time

import gymnasium as gym
import numpy as np
import torch
from imitation.algorithms.adversarial.airl import AIRL
from imitation.data.types import Trajectory
from imitation.data.wrappers import RolloutInfoWrapper
from imitation.rewards.reward_nets import BasicShapedRewardNet
from imitation.util.networks import RunningNorm
from imitation.util.util import make_vec_env
from stable_baselines3 import PPO

npz, seed, steps, gamma = sys.argv[1], int(sys.argv[2]), int(sys.argv[3]), float(sys.argv[4])
ppo_kwargs = json.loads(sys.argv[5])
torch.set_num_threads(1)
data = np.load(npz)
trajs = []
for i in range(int(data["n"])):
    obs, acts, nxt = data[f"obs_{i}"], data[f"acts_{i}"], data[f"next_{i}"]
    trajs.append(Trajectory(obs=np.concatenate([obs, nxt[-1:]]), acts=acts, infos=None, terminal=True))
venv = make_vec_env(
    "Pendulum-v1",
    n_envs=4,
    rng=np.random.default_rng(seed),
    post_wrappers=[lambda env, _: RolloutInfoWrapper(env)],
)
learner = PPO("MlpPolicy", venv, seed=seed, device="cpu", verbose=0, **ppo_kwargs)
reward_net = BasicShapedRewardNet(
    venv.observation_space,
    venv.action_space,
    use_action=False,
    discount_factor=gamma,
    normalize_input_layer=RunningNorm,
)
trainer = AIRL(
    demonstrations=trajs,
    demo_batch_size=1024,
    n_disc_updates_per_round=4,
    venv=venv,
    gen_algo=learner,
    reward_net=reward_net,
    allow_variable_horizon=True,
)
t0 = time.perf_counter()
trainer.train(steps)
wall = time.perf_counter() - t0
env = gym.make("Pendulum-v1")
returns = []
for s in range(2_000_000_000, 2_000_000_050):  # as phirl's side: scenes no demo (1000..) started in
    o, _ = env.reset(seed=s)
    done, total = False, 0.0
    while not done:
        o, r, term, trunc, _ = env.step(learner.predict(o, deterministic=True)[0])
        total += r
        done = term or trunc
    returns.append(total)
print(
    json.dumps(
        {
            "impl": "imitation",
            "seed": seed,
            "eval_return": float(np.mean(returns)),
            "eval_return_std": float(np.std(returns)),
            "wall_s": wall,
            "steps_per_s": steps / wall,
        }
    )
)
