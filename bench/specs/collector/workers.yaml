# Issue 15: does collecting PPO's rollouts in the env processes with a NumPy copy of the
# policy ("workers", SB3's order; the default since 2026-12-18) learn as SB3's collection does?
# Fast task, every arm on a subprocess vec env (8 envs, 2 processes) so only the collector
# differs; validation seeds 0-9 and evaluation seeds from 2,000,000,000 (as the protocol
# decisions); PHIRL with the library's defaults, 300k steps. Read with
# python bench/collector_comparison.py.  Data: python bench/fastlift_grid_data.py
name: collector-workers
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
  collector: workers
