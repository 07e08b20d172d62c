# pepperjax monorail: chapter 5 (the monorail harvester) recomputed beside the thesis, errata marked.
# Sweep with Hydra's multirun, e.g.:
#   pepperjax monorail -m design.n_packs=2,4,6 design.tx_turns=80,90 design.max_bend_deg=55,60,90
defaults:
  - base_monorail        # the typed schema (pepperjax.config.schema.MonorailConf)
  - _self_

design:                  # pepperjax.monorail.report.Design; defaults are the thesis's
  n_packs: 4             # 12 V 15 Ah Li-ion packs
  pack_capacity_Ah: 15.0
  rx_turns: 39           # Table 5-2
  tx_turns: 90
  fixed_length_mm: 250.0
  segment_length_mm: 300.0
  n_segments: 4
  max_bend_deg: 57.29577951308232   # 1 rad per segment: the toolkit's assumption, not the thesis's

cycle:                   # stage times (s) per bed section: the thesis gives none (assumptions)
  sections: 10
  recognition_s: 107.0
  picking_s: 60.0
  move_s: 5.0

figures: true

hydra:
  job:
    chdir: true
  run:
    dir: outputs/${hydra.job.config_name}/${now:%Y-%m-%d_%H-%M-%S}
  sweep:
    dir: multirun/${now:%Y-%m-%d_%H-%M-%S}
    subdir: ${hydra.job.num}
