# Issue 16, part 2: the budget B where PPO lifts. PPO on robosuite Lift's true dense reward with
# the settings the tuning study chose (results/tunes/lift_ppo/best_config.json: trial 9, validation
# return 107.4 at 200k steps), on five seeds the study never used, to 1M steps. The learning rate is
# constant, so the policy at step b of these runs is the final policy of a run with budget b: the
# in-training evaluations (20 episodes on selection seeds from 1,000,000,000, every 51,200 steps)
# are the learning curve B is read from; the final evaluation (100 episodes, seeds from
# 2,000,000,000) is the primary metric at 1M. Demos only satisfy the trainer (ppo does not learn
# from them); their reset seeds are kept apart from every evaluation's.
#   MUJOCO_GL=egl phirl demos generate --task lift --profile mh --num 10 --seed 0 --out data/lift_mh10.hdf5
#   MUJOCO_GL=egl phirl experiment run bench/specs/budget/lift_ppo.yaml --out data/experiments/budget_lift_ppo
#   python bench/budget_curve.py data/experiments/budget_lift_ppo
name: budget-lift-ppo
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
