# Issue 16, part 2, the off-policy option: SAC (phirl.offpolicy, learner "sac") on robosuite Lift's
# true dense reward, against the PPO arms of this folder at equal env steps. Every PPO arm rose
# (in-training success 0.70-0.85) and then fell (final 0.01-0.69); SAC is robosuite's own
# benchmark learner. SB3's SAC defaults (lr 3e-4, tau 0.005, batch 256, 256x256 nets, entropy
# coefficient learned), 10,000 random steps first, 2 gradient steps per step of the 8-env vec env
# (0.25 updates per env step: what two cores afford beside the physics). The discount is the
# tuned PPO's, so the reward horizon is the same. Declared before running: the primary metric is
# the final policy's success and return (100 episodes, seeds from 2,000,000,000), compared by seed
# with the PPO arms' in-training evaluations at the same step (20 episodes, seeds from 1e9).
#   MUJOCO_GL=egl phirl demos generate --task lift --profile mh --num 10 --seed 0 --out data/lift_mh10.hdf5
#   MUJOCO_GL=egl phirl experiment run bench/specs/budget/lift_sac.yaml --out data/experiments/budget_lift_sac
#   python bench/budget_curve.py data/experiments/budget_lift_sac
name: budget-lift-sac
task: lift
seeds: [11, 12, 13, 14, 15]
datasets:
  mh10:
    demos: ../../../data/lift_mh10.hdf5
methods: [ppo]
base:
  learner: sac
  total_steps: 256000          # 125 rounds of 8 envs x 256 steps
  n_envs: 8
  vec_processes: 2
  gamma: 0.9911130954261542
  eval_every: 25
  eval_episodes_during: 20
  eval_episodes: 100
  checkpoint_every: 25
  sac:
    steps_per_round: 256
    learning_starts: 10000
    gradient_steps: 2
