# pepperjax budget: each error source of a rig profile on alone / off with the rest on
defaults:
  - base_budget          # the typed schema (pepperjax.config.schema.BudgetAppConf)
  - dataset: angle_test
  - vision: thesis
  - cloud: thesis
  - model: cone
  - cpd: default
  - evaluation: default
  - posterior: none
  - rig: thesis
  - _self_

budget:
  posthoc:              # one angle test without the rigid motions; they are applied post hoc
    seed: 1
    n_fruits: 2
    angles_deg: [-45, -30, -15, 0, 15, 30, 45]
  sim:                  # one small angle test per configuration of the simulated sources
    enabled: true
    seed: 1
    n_fruits: 1
    angles_deg: [-45, 0, 45]

seed: 0
progress: true
hydra:
  job:
    chdir: true
  run:
    dir: outputs/${hydra.job.config_name}/${now:%Y-%m-%d_%H-%M-%S}
  sweep:
    dir: multirun/${now:%Y-%m-%d_%H-%M-%S}
    subdir: ${hydra.job.num}
