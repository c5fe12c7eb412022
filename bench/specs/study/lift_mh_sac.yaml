# Issue 16, part 3: PHIRL against AIRL on synthetic Lift MH with the off-policy learner (SAC),
# at the budget where SAC on Lift's true reward lifts (256k steps: final success 0.33 +- 0.12
# over seeds 11-15, results/budget/lift_sac). Same generator settings as that arm, so its numbers
# are the ceiling of this comparison; the reward learners keep their defaults (PHIRL = AIRL plus
# the four progress-alignment losses; nothing of either tuned, so neither had more tuning).
# 200 MH demos (reset seeds 0-199), 20% annotated by one simulated annotator (noise 3, multiples
# of 5), so the annotated demos include failed and hesitant ones.
# Declared before running (2026-12-24): the primary metric is the final policy's success rate and
# return (100 episodes, env seeds from 2,000,000,000), PHIRL - AIRL paired by seed (10 seeds,
# 11-20); in-training evaluations (20 episodes, seeds from 1,000,000,000) for the curves only.
# Data (from the repository root):
#   MUJOCO_GL=egl phirl demos generate --task lift --profile mh --num 200 --seed 0 --out data/lift_mh200.hdf5
#   phirl labels simulate --demos data/lift_mh200.hdf5 --task lift --out data/lift_mh200-labels
# Run one seed of both methods:
#   MUJOCO_GL=egl phirl experiment run bench/specs/study/lift_mh_sac.yaml --seed 11 --out data/experiments/study_lift_mh_sac
name: study-lift-mh-sac
task: lift
seeds: [11, 12, 13, 14, 15, 16, 17, 18, 19, 20]
datasets:
  mh200: {demos: ../../../data/lift_mh200.hdf5, labels: ../../../data/lift_mh200-labels}
methods: [phirl, airl]
annotated_fractions: [0.2]
base:
  learner: sac
  total_steps: 256000          # 125 rounds of 8 envs x 256 steps
  n_envs: 8
  vec_processes: 1             # two runs (one per method) side by side on two cores
  gamma: 0.9911130954261542
  eval_every: 25
  eval_episodes_during: 20
  eval_episodes: 100
  checkpoint_every: 25
  sac:
    steps_per_round: 256
    learning_starts: 10000
    gradient_steps: 2
