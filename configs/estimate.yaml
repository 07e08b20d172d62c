# pepperjax estimate: every measurement of a dataset through the pipeline -> results.parquet
defaults:
  - base_estimate        # the typed schema (pepperjax.config.schema.EstimateConf)
  - dataset: angle_test
  - vision: thesis
  - cloud: thesis
  - model: cone
  - cpd: default
  - evaluation: default
  - posterior: none
  - rig: ideal
  - pipeline: prototype2   # prototype1: Prototype I's estimator (thesis §3.2.2)
  - _self_

seed: 0
progress: true      # outputs go to the Hydra run directory (hydra.run.dir)
hydra:
  job:
    chdir: true
  run:
    dir: outputs/${hydra.job.config_name}/${now:%Y-%m-%d_%H-%M-%S}
  sweep:
    dir: multirun/${now:%Y-%m-%d_%H-%M-%S}
    subdir: ${hydra.job.num}
