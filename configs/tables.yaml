# pepperjax tables: the angle test with both methods -> Tables 3-2 / 3-3 + figures
defaults:
  - estimate
  - scenario: null     # prototype1: Table 3-1, Fig. 3-6/3-7 and the DBSCAN timing instead
  - _self_
cpd:
  method: both
prototype1:            # scenario=prototype1: pepperjax.prototype1_study.StudySettings
  seed: 4              # the datasets' seed: docs/prototype1.md's evaluation (development: seed 0; earlier rigs: 1-3)
  repeats: 12          # tables per rig, one scan per setting each (as the thesis's one table)
  rigs: [ideal, thesis]
  registrations: [icp] # icp: the thesis's SVD fit with closest-point pairs | cpd: CPD rigid
  tolerance_deg: 2.0
  n_greenhouse: 1      # two-fruit greenhouse scenes (Fig. 3-6/3-7)
