# Primary config of `cdpr sweep` (schema: sweep.config.SweepConfig).
defaults:
  - cdpr_config
  - dataset: ik31_grid
  - dataset@verify: verify_ik31
  - model: paper
  - space: paper_ik
  - _self_
  - experiment: null

hydra:
  run:
    dir: ${results_root}/${name}/hydra/run
  sweep:
    dir: ${results_root}/${name}/hydra
    subdir: ${hydra.job.num}
  callbacks:
    results:
      _target_: sweep.callbacks.ResultsCallback
  job:
    chdir: false
