# pepperjax prototype1: Prototype I's lab test (Table 3-1), greenhouse fits, DBSCAN timing (twin)
# (the same study as: pepperjax tables scenario=prototype1)
defaults:
  - base_prototype1      # the typed schema (pepperjax.config.schema.Prototype1Conf)
  - _self_

task: study             # study: Table 3-1, greenhouse, timing | fit: the rig fit (rig_fit.md) | cpd: ICP vs CPD variants

lab:
  seed: 4                # the datasets' seed: docs/prototype1.md's evaluation (development: seed 0; earlier rigs: 1-3)
  repeats: 12            # tables per rig, one scan per setting each (as the thesis's one table)
  rigs: [ideal, thesis]  # pepperjax.sim.prototype1.RIGS
  registrations: [icp]   # icp: the thesis's SVD fit with closest-point pairs; cpd: CPD rigid
  angles_deg: [90, 75, 60]
  tolerance_deg: 2.0     # thesis-like rig vs the thesis's mean |error| per set angle
  n_greenhouse: 1        # two-fruit greenhouse scenes per dataset (Fig. 3-6/3-7)

timing:
  enabled: true
  seed: 7
  subset_points: 6422

fit:                     # task=fit: pepperjax.prototype1_study.fit_study
  seed: 10               # the estimation bank's seed (used for nothing else)
  repeats: 6             # tables per slice-offset level, manipulator exact
  slice_sd_mm: [0, 1.5, 3, 6]   # slice-to-slice offset levels (std, mm) profiled
  splits: [pitch, roll]  # held out: the rows with set pitch (roll) 75; the first is the thesis rig's
  level_effect: true     # also fit an error shared by a table's scans at one set angle (false: offset + spread only)

dataset_path: null      # an existing dataset of `pepperjax simulate prototype1` (null: cached twins)
figures: true           # fig_3_6_front.png, fig_3_7_isometric.png: the greenhouse fits
progress: true

hydra:
  job:
    chdir: true
  run:
    dir: outputs/${hydra.job.config_name}/${now:%Y-%m-%d_%H-%M-%S}
