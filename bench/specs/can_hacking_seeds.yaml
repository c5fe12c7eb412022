# AIRL and PHIRL on synthetic PickPlaceCan MH, 5 seeds each, at the lift grid's budget (51,200
# steps): the rewards behind the 5-seed Touch-And-Stay plot in docs/RESULTS.md.
# Data: as in bench/specs/can_hacking.yaml.
# Run: phirl experiment run bench/specs/can_hacking_seeds.yaml --workers 2
name: can-hacking-seeds
task: can
datasets:
  mh: {demos: ../../data/can_mh30.hdf5, labels: ../../data/can_mh30-labels}
methods: [phirl, airl]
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
