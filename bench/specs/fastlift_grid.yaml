# PHIRL against every baseline, its ablations and annotated shares on the fast lift task, under the
# protocol of issue 14 (docs/RESULTS.md): final evaluation seeds from 3,000,000,000 and in-training
# selection seeds from 1,000,000,000, both disjoint from the demos' reset seeds (1000..1059); the
# defaults were decided on other training seeds (0-4) and other evaluation scenes (from
# 2,000,000,000; docs/BENCHMARKS.md, "Protocol decisions"), so this grid is their test set.
# The primary metric is the final policy's evaluation (100 episodes) success rate and return.
# PHIRL and AIRL get 10 seeds (paired: seed k of every method shares its PPO and reward-net
# initialisation, env seeds and discriminator batches; every phirl variant of seed k annotates the
# same demos, larger shares holding the smaller ones'); the other arms 5.
# Data: python bench/fastlift_grid_data.py
# Run:  phirl experiment run bench/specs/fastlift_grid.yaml --workers 2   (runs come headline first)
name: fastlift-grid
task: fastlift
datasets:
  rl-mh:
    demos: ../../data/fastlift_rl_mh.hdf5
    labels: ../../data/fastlift_rl_mh-labels
    preferences: ../../data/fastlift_rl_mh-prefs.json
methods: [phirl, airl, pref, airlpref, rank2reward, ppo]
seeds: [10, 11, 12, 13, 14]
seeds_by_variant:
  phirl: [10, 11, 12, 13, 14, 15, 16, 17, 18, 19]
  airl: [10, 11, 12, 13, 14, 15, 16, 17, 18, 19]
annotated_fractions: [0.2, 0.5, 1.0]
ablations: [none, delta, magnitude, potential, completion]
base:
  total_steps: 300000
  eval_every: 10
  eval_episodes_during: 10
  eval_episodes: 100
  eval_first_seed: 3000000000
  checkpoint_every: 10
