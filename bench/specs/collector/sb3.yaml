# Issue 15: the reference arm of the collector comparison: SB3's synchronous collect_rollouts
# ("sb3"; the default before 2026-12-18).
# Fast task, every arm on a subprocess vec env (8 envs, 2 processes) so only the collector
# differs; validation seeds 0-9 and evaluation seeds from 2,000,000,000 (as the protocol
# decisions); PHIRL with the library's defaults, 300k steps. Read with
# python bench/collector_comparison.py.  Data: python bench/fastlift_grid_data.py
name: collector-sb3
task: fastlift
seeds: [0, 1, 2, 3, 4, 5, 6, 7, 8, 9]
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
  vec_env: subproc
  vec_processes: 2
  collector: sb3
