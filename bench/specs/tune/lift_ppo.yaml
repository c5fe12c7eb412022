# Issue 16, part 2: PPO's own settings on robosuite Lift's true dense reward, before looking for
# the budget B where PPO lifts. Trials of 200k steps (PPO with the library defaults had no success
# at 264k, first successes near 330k), so the score is the validation return of the final policy
# (20 episodes, selection seeds from 1,000,000,000), not success. The demos only satisfy the
# trainer (method ppo does not learn from them); their reset seeds are kept apart from every
# evaluation's.
#   MUJOCO_GL=egl phirl demos generate --task lift --profile mh --num 10 --seed 0 --out data/lift_mh10.hdf5
#   MUJOCO_GL=egl phirl tune bench/specs/tune/lift_ppo.yaml --out data/tunes/lift_ppo
name: lift_ppo
task: lift
method: ppo
dataset: {demos: ../../../data/lift_mh10.hdf5}
seed: 0
trials: 12
validation_episodes: 20
sampler_seed: 0
base:
  total_steps: 200704          # 98 rounds of 8 envs x 256 steps
  n_envs: 8
  eval_every: 14
  eval_episodes_during: 10
params:
  ppo.learning_rate: {low: 5.0e-5, high: 2.0e-3, log: true}
  gamma: {low: 0.95, high: 0.995}
  ppo.clip_range: {choices: [0.1, 0.2, 0.3]}
  ppo.n_epochs: {choices: [5, 10, 20]}
  ppo.log_std_init: {low: -1.5, high: 0.0}
pruner: {startup_trials: 4, warmup_evaluations: 2}
