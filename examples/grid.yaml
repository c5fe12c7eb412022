# A small experiment grid to start from (README, "Experiment grids"): PHIRL and AIRL on the fast
# task's demos and simulated labels that the README's "Using the library from the command line"
# block makes (data/mh.hdf5, data/mh-labels), two seeds. Paths are relative to this file.
#   phirl experiment run examples/grid.yaml --workers 2
#   phirl experiment report data/experiments/example-grid
# A real study: more seeds, a budget where policies succeed, and the paper's baselines (see
# bench/specs/ for the ones behind docs/RESULTS.md).
name: example-grid
task: fastlift
datasets:
  mh: {demos: ../data/mh.hdf5, labels: ../data/mh-labels}
methods: [phirl, airl]
seeds: [0, 1]
annotated_fractions: [0.2]
base:
  total_steps: 40960
  eval_every: 5
  eval_episodes_during: 5
  eval_episodes: 20
