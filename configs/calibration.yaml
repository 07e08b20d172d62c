# pepperjax calibration: fit the stem posterior's discrepancy term per CPD method on training
# greenhouse scenes and report coverage / the touch check on held-out scenes of other seeds.
# Outputs go to the Hydra run directory (coverage.md/csv, touch.csv, touch_curves.csv, terms.yaml,
# reliability.png, touch_tradeoff.png). calibration.rig=thesis simulates the seeds on the thesis
# rig profile (configs/rig/thesis.yaml); its terms ship as configs/posterior/laplace_thesis.yaml.
defaults:
  - vision: thesis
  - cloud: thesis
  - model: cone
  - cpd: default
  - _self_

seed: 0
calibration:
  cache_dir: ${oc.env:PEPPERJAX_CACHE,${oc.env:HOME}/.cache/pepperjax}/posterior_calibration
  cpd_methods: [rigid, affine]
  rig: ideal                 # rig profile of the simulated seeds (ideal | thesis); keys terms.yaml
  train:                     # fitted on (simulated once per seed, or `paths`: dataset folders)
    seeds: [101, 102]
    n_fruits: 75
    paths: null
  test:                      # held out: never fitted on
    seeds: [201, 202]
    n_fruits: 75
    paths: null
  laplace: {max_steps: 256}
  options: {}                # pepperjax.posterior.ModelOptions fields
  prior: {}                  # pepperjax.posterior.StemPrior fields
  features: [visible_fraction, extent, log_trace, log_length]   # chosen by a split of training seed 101
  ridge: 1.0                 # precision of the Gaussian prior on the scale model's weights
  level: 0.9                 # conformal step: training 90 % coverage exact, dof for the 50 %
  n_groups: 3                # Mondrian conformal groups on the scale model's risk score
  tails: mixture             # per group: mixture (fit / gross miss: k, rho by the 50 / 90 % regions, w by ML) | t
  touch:                     # touch-check rule: miss_model (logistic P(miss)) | p_capture
    rule: miss_model
    features: null           # null: the scale model's features
    c: 0.3                   # inverse L2 penalty of the logistic fit
    caught: null             # miss_model: null = threshold of least expected cost (costs); a share
                             # (e.g. 0.9) = the fewest checks catching it of the out-of-fold misses
  capture_radius_mm: 15.0
  costs: {miss: 10.0, check: 1.0}   # expected-cost touch-check rule (a skipped fruit: a miss)
  tables_only: false         # true: only simulate / compute and cache the per-fruit tables (no fit)
  cv: {}                     # candidates compared leaving one training dataset out: name -> settings that
                             # replace the above (features, touch_features, caught, n_groups, tails,
                             # touch_rule; {}: as above); writes cv.md / cv.csv before the held-out fit
  cv_only: false             # true: the cross-validation only (no held-out split needed)
  n_emcee: 15                # emcee on this many held-out fruits per CPD method (0: none)
  emcee: {n_walkers: 24, n_steps: 1000, burn: 300}
hydra:
  job:
    chdir: true
  run:
    dir: outputs/calibration/${now:%Y-%m-%d_%H-%M-%S}
