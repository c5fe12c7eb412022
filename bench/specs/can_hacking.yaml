# AIRL and PHIRL on synthetic PickPlaceCan MH at a budget this 2-core machine finishes in minutes: the
# rewards behind the Touch-And-Stay plot in docs/RESULTS.md (not the paper-scale study).
# Data (from the repository root):
#   phirl demos generate --task can --profile mh --num 30 --seed 0 --out data/can_mh30.hdf5
#   phirl labels simulate --demos data/can_mh30.hdf5 --out data/can_mh30-labels
#   phirl demos hacking --kind touch-and-stay --num 5 --out data/can_hacking.hdf5
name: can-hacking
task: can
datasets:
  mh: {demos: ../../data/can_mh30.hdf5, labels: ../../data/can_mh30-labels}
methods: [phirl, airl]
seeds: [0]
annotated_fractions: [0.2]
base:
  total_steps: 102400
  n_envs: 8
  eval_every: 10
  eval_episodes_during: 5
  eval_episodes: 20
  checkpoint_every: 5
  # its results were made with SB3's collection (the default then): rerun them alike
  collector: sb3
