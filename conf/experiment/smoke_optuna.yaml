# @package _global_
# The smoke sweep searched by Optuna instead of enumerated: each trial trains ONE tiny
# architecture (arch.*; `bundle` stays -1) and returns its newton_success (maximized).
# Trials are asked for in batches of n_jobs; each batch is one launch (with
# hydra/launcher=local_slurm or slurm_cluster: one SLURM job array of n_jobs tasks).
#
#   cdpr sweep -m experiment=smoke_optuna                                   # journal file (default)
#   cdpr sweep -m experiment=smoke_optuna hydra/launcher=local_slurm \
#       hydra.sweeper.storage=postgresql+psycopg2://USER:PASS@HOST:5432/DB hydra.sweeper.study_name=NAME
#
# Storage: `journal:${results_root}/${name}/optuna.journal` unless hydra.sweeper.storage is set
# (an SQLAlchemy URL); see docs/cluster.md.
defaults:
  - smoke                                  # same datasets, model (5 epochs, width 16) as experiment=smoke
  - override /hydra/sweeper: cdpr_optuna
  - override /hydra/sweeper/sampler: tpe
  - _self_

name: smoke_optuna

hydra:
  sweeper:
    direction: maximize
    n_trials: 6
    n_jobs: 2
    sampler:
      seed: 0
    params:
      arch.layers: choice(1, 2)
      arch.activation_1: choice(relu, tanh)
      arch.activation_2: choice(relu, tanh)
      arch.formulation: choice(Fx1_Fz1_Fz2, Fx2_Fz1_Fz2)
