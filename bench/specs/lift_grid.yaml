# PHIRL and the four baselines of the paper on synthetic Lift PH and MH, 5 seeds, at the budget
# this 2-core machine finishes in about 80 minutes (4% of the paper's 1.28M steps; docs/RESULTS.md).
# Two runs at a time, each with its 8 envs in one process (vec_processes 1).
# Data (from the repository root):
#   for p in ph mh; do
#     phirl demos generate --task lift --profile $p --num 50 --seed 0 --out data/lift_${p}50.hdf5
#     phirl labels simulate --demos data/lift_${p}50.hdf5 --out data/lift_${p}50-labels
#     phirl labels simulate-preferences --demos data/lift_${p}50.hdf5 --task lift --pairs 300 \
#       --error-rate 0.1 --out data/lift_${p}50-prefs.json
#   done
#   # held out in scenes as well as names (demo reset seeds 100000.., the grid's are 0..49):
#   phirl demos generate --task lift --profile mh --num 30 --seed 100000 --out data/lift_mh30-heldout.hdf5
# Run: phirl experiment run bench/specs/lift_grid.yaml --workers 2
# Reward quality: phirl analyse progress --experiment data/experiments/lift-grid \
#   --demos data/lift_mh30-heldout.hdf5 --out data/experiments/lift-grid/progress-heldout
# Evaluation seeds are the defaults (final from 2,000,000,000, selection from 1,000,000,000).
name: lift-grid
task: lift
datasets:
  ph: {demos: ../../data/lift_ph50.hdf5, labels: ../../data/lift_ph50-labels, preferences: ../../data/lift_ph50-prefs.json}
  mh: {demos: ../../data/lift_mh50.hdf5, labels: ../../data/lift_mh50-labels, preferences: ../../data/lift_mh50-prefs.json}
methods: [phirl, airl, pref, airlpref, rank2reward]
seeds: [0, 1, 2, 3, 4]
annotated_fractions: [0.2]
base:
  total_steps: 51200
  n_envs: 8
  vec_processes: 1
  eval_every: 10
  eval_episodes_during: 5
  eval_episodes: 50
  checkpoint_every: 5
  # its results were made with SB3's collection (the default then): rerun them alike
  collector: sb3
