# AIRL, imitation's form: PPO on f with an entropy bonus 0.01, logit f - log pi
# Issue 14's decisions (docs/BENCHMARKS.md, "Protocol decisions"); data: python bench/fastlift_grid_data.py
name: entropy-f-entbonus
task: fastlift
seeds: [0, 1, 2, 3, 4]
annotated_fractions: [0.2]
datasets:
  rl-mh:
    demos: ../../../data/fastlift_rl_mh.hdf5
    labels: ../../../data/fastlift_rl_mh-labels
methods: [airl]
base:
  total_steps: 300000
  eval_every: 10
  eval_episodes_during: 10
  eval_episodes: 100
  checkpoint_every: 10
  ppo: {ent_coef: 0.01}
