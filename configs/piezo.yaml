# pepperjax piezo sweep|stability|detect: the piezo touch sensor's tests (thesis §4.4.5)
defaults:
  - base_piezo         # the typed schema (pepperjax.config.schema.PiezoConf)
  - piezo_task: sweep
  - _self_

seed: 0
source: sim          # sim: the twin (pepperjax.sim.piezo) | mcap: a log of /piezo/packets
log_path: null       # the MCAP log when source=mcap (relative to the launch directory)
level: packets       # sim only: packets (ADC samples -> eq. 4-10) | energies (drawn directly)
write_log: false     # sim only: also write the simulated packets to packets.mcap in the run dir

sensor: {}           # overrides of pepperjax.sim.piezo.PiezoSpec numbers, e.g. freq_jitter_hz: 20

detector:            # pepperjax.touch.TouchDetector / detect_stream
  n_calib: 20        # packets averaged into the baseline
  n_debounce: 3      # consecutive packets over threshold to fire
  release: 0.5       # contact ends under release * threshold
  recal_period_s: 600.0

hydra:
  job:
    chdir: true
  run:
    dir: outputs/piezo/${piezo_task.name}/${now:%Y-%m-%d_%H-%M-%S}
  sweep:
    dir: multirun/piezo/${now:%Y-%m-%d_%H-%M-%S}
    subdir: ${hydra.job.num}
