# pepperjax simulate SCENARIO out_dir=DIR seed=S n_fruits=K [angles_deg=[...]]
#   SCENARIO: angle_test (10 lab fruits x 7 x 7 platform poses) | greenhouse (occluded scenes)
#             | prototype1 (Prototype I: the lab cylinder at Table 3-1's angles, two-fruit scenes)
defaults:
  - base_simulate      # the typed schema (pepperjax.config.schema.SimulateConf)
  - scenario: angle_test
  - _self_

out_dir: ???          # dataset folder (MCAP files + manifest.jsonl)
seed: 0               # integer >= 0; everything is deterministic given the seed
n_fruits: null        # null: the scenario's default (angle test 10 lab fruits, greenhouse 40 targets)
angles_deg: [-45, -30, -15, 0, 15, 30, 45]   # angle test: used for both alpha and beta
n_jobs: 2             # joblib processes
progress: true        # tqdm progress bar
