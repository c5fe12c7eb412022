# Issue 16, part 2, third arm: PPO with the library's own defaults (learning rate 3e-4 constant,
# gamma 0.99, clip 0.2, 10 epochs, log std init -0.5, 8 envs x 256 steps, batch 256), to 1M steps.
# lift_ppo.yaml's tuned settings (chosen on one seed at 200k steps) learned and then collapsed on
# every seed; the defaults were never a trial of the tuning study and were only measured to 330k
# (first successes there). This arm asks whether the gentler default update holds what it learns.
# Declared before running: the primary metric is the final policy's success and return (100
# episodes, seeds from 2,000,000,000), paired by seed with lift_ppo.yaml's runs; B as
# bench/budget_curve.py reads it from the in-training evaluations (20 episodes on selection seeds
# from 1,000,000,000, every 51,200 steps; constant learning rate, so the policy at step b is a
# budget-b run's final policy).
#   MUJOCO_GL=egl phirl demos generate --task lift --profile mh --num 10 --seed 0 --out data/lift_mh10.hdf5
#   MUJOCO_GL=egl phirl experiment run bench/specs/budget/lift_ppo_defaults.yaml --out data/experiments/budget_lift_ppo_defaults
#   python bench/budget_curve.py data/experiments/budget_lift_ppo_defaults
name: budget-lift-ppo-defaults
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
  eval_every: 25
  eval_episodes_during: 20
  eval_episodes: 100
  checkpoint_every: 25
