# PHIRL, completion return = sum of g over the demo's frames
# Under the entropy decision (AIRL's logit f alone, PPO on f; entropy-f-nopolicyterm).
# Issue 14's decisions (docs/BENCHMARKS.md, "Protocol decisions"); data: python bench/fastlift_grid_data.py
name: completion-sum-g
task: fastlift
seeds: [0, 1, 2, 3, 4]
annotated_fractions: [0.2]
datasets:
  rl-mh:
    demos: ../../../data/fastlift_rl_mh.hdf5
    labels: ../../../data/fastlift_rl_mh-labels
methods: [phirl]
base:
  total_steps: 300000
  eval_every: 10
  eval_episodes_during: 10
  eval_episodes: 100
  checkpoint_every: 10
  airl: {disc_policy_term: false}
  align: {completion_return: sum_g}
