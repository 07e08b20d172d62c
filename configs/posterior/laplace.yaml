# Stem posterior by the Laplace approximation (pepperjax.posterior.stem_posterior with
# Laplace()), used by `pepperjax estimate posterior=laplace` (columns cp_cov_*,
# p_capture, needs_touch_check). method: the strategy, built from its _target_.
# Fitted for the IDEAL rig profile (the twin without the real rig's systematic errors; for
# rig=thesis use posterior=laplace_thesis, fitted earlier with t tails). The discrepancy and
# the touch-check rule (per CPD method) were fitted on training greenhouse scenes (seeds 101, 102;
# 55 and 60 targets, 108 fitted rows per CPD method) and checked on held-out ones (seeds 201,
# 202, 203; 50, 38 and 60 targets, 144 fitted fruits per CPD method; docs/figures/posterior_coverage.md) by
#   pepperjax simulate greenhouse out_dir=D/gh-101 seed=101 n_fruits=55   (102: 60, 201: 50, 202: 38, 203: 60)
#   pepperjax calibration 'calibration.train.paths=[D/gh-101,D/gh-102]' \
#     'calibration.test.paths=[D/gh-201,D/gh-202,D/gh-203]' calibration.n_emcee=0
# (its terms.yaml, copied here; calibration.n_groups=3, calibration.tails=mixture as in
# configs/calibration.yaml); rerun that command to refit. (The scenes are seeded per fruit index,
# so the first k fruits of a larger run are the n_fruits=k dataset.)
# A ScaleModel's log scale per axis (depth, side, axis of the fruit) is
# log_std0 + weights . (x - x_mean) / x_scale + log k_g, x = the fit's evidence features,
# g its Mondrian group (eta = weights . z between group_edges). tails: mixture: the error is a
# fit of the fruit, N(b, S), or (probability group_weight w_g) a gross miss, N(b, rho_g^2 S),
# rho_g = group_ratio; S = k_g^2 diag(s^2) + the model covariance; k_g and rho_g make the
# training 50 % and 90 % regions cover exactly (conformal), w_g is the maximum-likelihood weight.
# touch_rule: P(miss) = logistic on the same features (their squares and products); a fruit is
# sent to a touch check when P(miss) > threshold (expected cost: miss 10, check 1, on
# out-of-fold training predictions); threshold_by_method: the P(capture) rule's thresholds (used
# only for a method without a touch_rule).
method:
  _target_: pepperjax.posterior.Laplace
  max_steps: 256
rig: ideal
capture_radius_mm: 15.0
threshold: 0.9
threshold_by_method:
  affine: 0.937000001
  rigid: 0.8170000009999999
touch_rule:
  affine:
    kind: miss_model
    features:
    - visible_fraction
    - extent
    - log_trace
    - log_length
    x_mean:
    - 0.6757925735057286
    - 0.7734316798647186
    - 1.24932755767315
    - -0.5013705512417328
    x_scale:
    - 0.23388176007590664
    - 0.21507546911855488
    - 0.5007013996516756
    - 0.5564779815640987
    intercept: -0.8667975065696879
    weights:
    - -0.45058660333225975
    - -0.3881047851234848
    - 0.7056896851476642
    - -0.2506379567508125
    - 0.34241916564824226
    - -0.09900470323777998
    - 0.22901504929822245
    - 0.10695465627397766
    - -0.1547084995992481
    - 0.42726609737658094
    - -0.05002505310596852
    - -0.11695411078769663
    - 0.09610759404986177
    - 0.2894513932046767
    threshold: 0.13451327537381147
    radius_mm: 15.0
  rigid:
    kind: miss_model
    features:
    - visible_fraction
    - extent
    - log_trace
    - log_length
    x_mean:
    - 0.7040332720766032
    - 0.7928175283583888
    - 1.1838494802369062
    - -0.4036454809368847
    x_scale:
    - 0.2054170121249629
    - 0.19121526956879367
    - 0.43239531539099263
    - 0.34678471542556627
    intercept: -0.9878673621411698
    weights:
    - -0.5373103767912927
    - -0.3753794004697245
    - 0.7713600530051926
    - -0.38363874267218556
    - 0.25027979118496646
    - -0.025954913905052467
    - 0.2471310474001061
    - -0.11811386876611334
    - 0.062010515362492385
    - 0.1623978103927401
    - -0.03706489984197597
    - 0.11812603129856393
    - 0.14696193468971017
    - -0.04876497506842611
    threshold: 0.1110468505777408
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
    - 1.062616229057312
    - 0.15103691816329956
    - 6.571542739868164
    log_std0:
    - 1.295778751373291
    - 1.1212472915649414
    - 1.0681309700012207
    weights:
    - -0.8007075190544128
    - 0.16284267604351044
    - 0.03863685578107834
    - -0.11283333599567413
    x_mean:
    - 0.6680270317711077
    - 0.7718153731672912
    - 1.231583957080772
    - -0.5020826265749979
    x_scale:
    - 0.23351121281965648
    - 0.21259256534039675
    - 0.736628580960596
    - 0.5480631332924721
    k: 1.0
    max_log_std: 5.0106352940962555
    dof: .inf
    group_edges:
    - -0.5297768307248606
    - 0.23628616195896648
    group_k:
    - 1.3143124043516554
    - 0.9174329857664696
    - 0.9704767009373554
    group_dof:
    - .inf
    - .inf
    - .inf
    tails: mixture
    gross_weight: 0.0
    gross_ratio: 1.0
    group_weight:
    - 0.1
    - 0.14
    - 0.36
    group_ratio:
    - 4.11256589048409
    - 17.97024831947233
    - 4.2935938211244995
  rigid:
    kind: scale_model
    features:
    - visible_fraction
    - extent
    - log_trace
    - log_length
    bias_mm:
    - 1.217879056930542
    - 0.10710272938013077
    - 6.559771537780762
    log_std0:
    - 1.2868764400482178
    - 1.31368887424469
    - 1.2528209686279297
    weights:
    - -0.9122818112373352
    - -0.16354067623615265
    - 0.060094740241765976
    - 0.2251766175031662
    x_mean:
    - 0.6847463577321398
    - 0.7850973596805955
    - 1.1269323894411247
    - -0.42338588816801104
    x_scale:
    - 0.21399879570173502
    - 0.19316390146250262
    - 0.6309533842760984
    - 0.35567022420764827
    k: 1.0
    max_log_std: 5.0106352940962555
    dof: .inf
    group_edges:
    - -0.572799985389371
    - 0.37728821832156817
    group_k:
    - 1.3765222345376866
    - 0.8207226302052313
    - 2.005002837444268
    group_dof:
    - .inf
    - .inf
    - .inf
    tails: mixture
    gross_weight: 0.0
    gross_ratio: 1.0
    group_weight:
    - 0.1
    - 0.2
    - 0.12
    group_ratio:
    - 3.402917266089259
    - 11.877836618237579
    - 5.8950429463668605
