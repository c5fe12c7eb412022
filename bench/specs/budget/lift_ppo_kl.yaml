# Issue 16, part 2, second arm: the tuned PPO of lift_ppo.yaml with one change, target_kl 0.02
# (an update's epochs stop once the approximate KL to the collecting policy passes 1.5 x 0.02).
# lift_ppo.yaml's seeds 11-13 each reached 0.75-0.85 in-training success and then collapsed
# (final 0.69 / 0.32 / 0.01): 20 epochs at lr 6.8e-4 with clip 0.3 can move the policy far in one
# update. A KL bound keeps the step size independent of the budget (a decaying learning rate would
# not), so the in-training curve still reads as the budget curve. Declared before running: the
# primary metric is the final policy's success and return (100 episodes, seeds from
# 2,000,000,000), paired by seed with lift_ppo.yaml's runs; B as bench/budget_curve.py reads it.
#   MUJOCO_GL=egl phirl demos generate --task lift --profile mh --num 10 --seed 0 --out data/lift_mh10.hdf5
#   MUJOCO_GL=egl phirl experiment run bench/specs/budget/lift_ppo_kl.yaml --out data/experiments/budget_lift_ppo_kl
#   python bench/budget_curve.py data/experiments/budget_lift_ppo_kl
name: budget-lift-ppo-kl
task: lift
seeds: [11, 12, 13, 14, 15]
datasets:
  mh10:
    demos: ../../../data/lift_mh10.hdf5
methods: [ppo]
base:
  total_steps: 1001472         # 489 rounds of 8 envs x 256 steps
  n_envs: 8
  vec_processes: 2
  gamma: 0.9911130954261542
  eval_every: 25
  eval_episodes_during: 20
  eval_episodes: 100
  checkpoint_every: 25
  ppo:
    n_steps: 256
    batch_size: 256
    n_epochs: 20
    learning_rate: 0.0006773717303838073
    clip_range: 0.3
    log_std_init: -0.328298845186906
    target_kl: 0.02
