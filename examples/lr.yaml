# A small hyperparameter search to start from (README, "Hyperparameter search"): PHIRL's PPO
# learning rate and clip range on the fast task, eight trials. Paths are relative to this file.
#   phirl tune examples/lr.yaml --workers 2
#   phirl train --config data/tunes/example-lr/best_config.json --out runs/tuned --seed 1
name: example-lr
task: fastlift
method: phirl
dataset: {demos: ../data/mh.hdf5, labels: ../data/mh-labels}
seed: 0
trials: 8
validation_episodes: 10
base:
  total_steps: 40960
  eval_every: 5
  eval_episodes_during: 5
params:
  ppo.learning_rate: {low: 1.0e-5, high: 1.0e-3, log: true}
  ppo.clip_range: {choices: [0.1, 0.2, 0.3]}
