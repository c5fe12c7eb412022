# Issue 20, part 2: does active choice of what to annotate beat a random choice? This arm: random.
# Declared before running (2026-12-24, session 17; not run yet). Its twin, fastlift_active.yaml,
# differs only in `annotated_selection`; seed k of both arms shares everything else (PPO and
# reward-net initialisation, env seeds, the random start of the active arm is random's first demos).
# Data: python bench/fastlift_grid_data.py (60 RL-expert MH demos, reset seeds 1000..1059, and 30
# held-out demos from disjoint scenes, reset seeds 5000..); labels from the heterogeneous simulated
# panel (four annotators with their own offset, scale, noise and rounding: labels-panel).
# Budgets: 2, 4, 8, 16 demos of 60 (20, 40, 80, 160 labelled segments) and all 60 (600). At 2 and
# at 60 the arms annotate the same demos by construction (active's random start is 2 demos; all is
# all): there they check the pairing, and 60 is random's "all labels" reference.
# Primary metrics, per budget, active - random paired by seed (10 seeds):
#   1. learned-reward quality on the held-out demos: Spearman of g with true progress, all frames
#      pooled, and with the task's dense reward (`phirl analyse progress --experiment OUT --demos
#      data/fastlift_rl_mh-heldout.hdf5 --out OUT/progress-heldout`);
#   2. the final policy's return and success (100 episodes, env seeds from 3,000,000,000).
# Goal (issue 20): active reaches random's quality with all labels using at most half of them, or at
# equal labels is better with p < 0.05; otherwise random stays the default, and the report says so.
# Run: phirl experiment run bench/specs/active/fastlift_random.yaml --workers 2
name: active-fastlift-random
task: fastlift
datasets:
  rl-mh:
    demos: ../../../data/fastlift_rl_mh.hdf5
    labels: ../../../data/fastlift_rl_mh-labels-panel
methods: [phirl]
seeds: [10, 11, 12, 13, 14, 15, 16, 17, 18, 19]
annotated_fractions: [0.0333333333, 0.0666666667, 0.1333333333, 0.2666666667, 1.0]
base:
  annotated_selection: random
  total_steps: 300000
  eval_every: 10
  eval_episodes_during: 10
  eval_episodes: 100
  eval_first_seed: 3000000000
  checkpoint_every: 10
