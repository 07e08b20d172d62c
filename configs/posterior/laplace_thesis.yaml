# Stem posterior by the Laplace approximation (pepperjax.posterior.stem_posterior with
# Laplace()), used by `pepperjax estimate posterior=laplace_thesis` (columns cp_cov_*, p_capture,
# needs_touch_check).
# Fitted for the THESIS rig profile (configs/rig/thesis.yaml: extrinsics, platform, LIDAR and
# fruit-shape errors of the real rig); use with `pepperjax estimate rig=thesis posterior=laplace_thesis`.
# The terms of laplace.yaml (ideal rig) cover only 56-60 % on these scenes: they do not carry over.
# Fitted on thesis-rig greenhouse scenes of seeds 302, 303 (40 targets each; 140 fitted rows) and
# checked on held-out seeds 301 (30 targets) and 304 (40) (62 fitted fruits per CPD method;
# docs/figures/posterior_coverage.md) by
#   python -c "from pepperjax.sim.scenes import greenhouse; greenhouse('D/ghthesis-302', seed=302,
#              n_fruits=40, rig='thesis')"   (also 303; 301 with n_fruits=30, 304)
#   pepperjax calibration calibration.rig=thesis 'calibration.train.paths=[D/ghthesis-302,D/ghthesis-303]' \
#     'calibration.test.paths=[D/ghthesis-301,D/ghthesis-304]'
# (its terms.yaml, copied here); rerun that command to refit (or calibration.rig=thesis with
# calibration.train.seeds / test.seeds to simulate the scenes first).
# A ScaleModel's log scale per axis (depth, side, axis of the fruit) is
# log_std0 + weights . (x - x_mean) / x_scale + log k_g, x = the fit's evidence features,
# g its Mondrian group (eta = weights . z between group_edges), dof_g its tails
# (multivariate t). touch_rule: P(miss) = logistic on the same features (their squares and
# products); a fruit is sent to a touch check when P(miss) > threshold (expected cost:
# miss 10, check 1, on out-of-fold training predictions); threshold_by_method: the
# P(capture) rule's thresholds (used only for a method without a touch_rule).
method:               # the strategy (pepperjax.posterior.Laplace), built from its _target_
  _target_: pepperjax.posterior.Laplace
  max_steps: 256
rig: thesis
capture_radius_mm: 15.0
threshold: 0.9
threshold_by_method:
  affine: 0.3165
  rigid: 0.074
touch_rule:
  affine:
    kind: miss_model
    features:
    - visible_fraction
    - extent
    - log_trace
    - log_length
    x_mean:
    - 0.6732645664901032
    - 0.7898336171491985
    - 1.445220180296484
    - -0.5193170183223037
    x_scale:
    - 0.20429958884766522
    - 0.20723883584448444
    - 0.41559653306694505
    - 0.4403069657829693
    intercept: -0.3685807046526063
    weights:
    - -0.12610600772310165
    - -0.165659143534627
    - 0.46725395203311026
    - -0.2084483134735952
    - 0.24353535607857718
    - -0.28520337595575856
    - 0.35810174554204505
    - -0.011432602165274737
    - 0.03648366828413086
    - 0.40422603493630205
    - 0.014816512924047839
    - 0.39023227817091455
    - 0.16684323750382785
    - 0.18242622135297512
    threshold: 0.0
    radius_mm: 15.0
  rigid:
    kind: miss_model
    features:
    - visible_fraction
    - extent
    - log_trace
    - log_length
    x_mean:
    - 0.6937485894831866
    - 0.8119285189542826
    - 1.4453240754448873
    - -0.4560155518223388
    x_scale:
    - 0.1928040916772446
    - 0.19497657166739712
    - 0.3856634299471984
    - 0.34527715490028604
    intercept: -0.6438807538509045
    weights:
    - -0.14967013823489855
    - -0.1851614135446502
    - 0.5891791676931415
    - -0.22491114439278806
    - 0.37174220747836895
    - -0.17380283813929323
    - 0.3199352743306134
    - -0.1238253008585131
    - 0.011617031787785476
    - 0.19085979132687114
    - -0.010559444319723865
    - 0.13933262556189283
    - 0.07728385068175041
    - 0.059743056630858535
    threshold: 0.08140877056537163
    radius_mm: 15.0
seed: 0
options:
  shape: true
  infer_sigma: true
  infer_delta: true
  w: 0.05
  n_points: 512
  n_eff: null
prior: {}
discrepancy:
  affine:
    kind: scale_model
    features:
    - visible_fraction
    - extent
    - log_trace
    - log_length
    bias_mm:
    - -2.294435501098633
    - 0.13095472753047943
    - 8.528082847595215
    log_std0:
    - 1.847510814666748
    - 1.9575036764144897
    - 1.3055050373077393
    weights:
    - -0.5292307138442993
    - 0.06620600074529648
    - 0.08282472938299179
    - 0.00831565260887146
    x_mean:
    - 0.6742721733243061
    - 0.7918631431507566
    - 1.428686810198612
    - -0.5161387826297245
    x_scale:
    - 0.203673221395483
    - 0.20639681827880696
    - 0.45716509134901767
    - 0.4366498905003157
    k: 4.136863008979236
    max_log_std: 5.0106352940962555
    dof: 3.9185800697256314
    group_edges:
    - -0.319108810160826
    - 0.1080736665214865
    group_k:
    - 5.916756595410609
    - 2.4545175946928244
    - 8.29077714067067
    group_dof:
    - .inf
    - 2.797288035775375
    - .inf
  rigid:
    kind: scale_model
    features:
    - visible_fraction
    - extent
    - log_trace
    - log_length
    bias_mm:
    - -1.604633092880249
    - 0.4336271286010742
    - 8.400662422180176
    log_std0:
    - 1.8673404455184937
    - 2.018580913543701
    - 1.5507326126098633
    weights:
    - -0.6533095240592957
    - 0.33375757932662964
    - 0.0921691283583641
    - -0.26498696208000183
    x_mean:
    - 0.6840216655382532
    - 0.8000649138232527
    - 1.3626066428298038
    - -0.48271298976026883
    x_scale:
    - 0.19835730265689788
    - 0.20116715888081424
    - 0.6094635456961498
    - 0.3704157069742372
    k: 4.541441960327811
    max_log_std: 5.0106352940962555
    dof: 5.489341664665089
    group_edges:
    - -0.40016950528441336
    - 0.16178091061550448
    group_k:
    - 6.684590458506264
    - 5.849496849623028
    - 4.502666649400526
    group_dof:
    - .inf
    - 2.797288035775375
    - 4.905949614823549
