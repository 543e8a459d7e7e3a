# @package _global_
# The demo's Optuna stage: TPE over per-layer activations of 2-3 layer MLPs and the
# formulation, in the same sweep folder as `demo` (journal-file storage results/demo/optuna.journal).
defaults:
  - demo
  - override /hydra/sweeper: cdpr_optuna

arch:
  seed: 1  # a grid model drawn again is a new model (seed 1), not a duplicate of the grid's

hydra:
  sweeper:
    direction: maximize
    n_trials: 2
    n_jobs: 1
    sampler:
      seed: 0
    params:
      arch.layers: choice(2, 3)
      arch.activation_1: choice(relu, leaky_relu, celu)
      arch.activation_2: choice(relu, leaky_relu, celu)
      arch.activation_3: choice(relu, leaky_relu, celu)
      arch.formulation: choice(Fx1_Fz1_Fz2, Fx2_Fz1_Fz2)
