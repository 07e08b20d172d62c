# Stem posterior by MCMC (pepperjax.posterior.stem_posterior with Emcee(...), emcee's
# EnsembleSampler), used by `pepperjax estimate posterior=emcee` (columns cp_cov_*,
# p_capture, needs_touch_check). method: the strategy, built from its _target_.
# Fitted for the IDEAL rig profile (the twin without the real rig's systematic errors; for
# rig=thesis use posterior=laplace_thesis, fitted earlier with t tails). The discrepancy and
# the touch-check rule (per CPD method) were fitted on training greenhouse scenes (seeds 101, 102,
# 103; 55, 60 and 60 targets, 165 rows per CPD method) and checked on held-out ones (seeds 201,
# 202, 203; 50, 38 and 60 targets, 144 fitted fruits per CPD method; docs/figures/posterior_coverage.md) by
#   pepperjax simulate greenhouse out_dir=D/gh-101 seed=101 n_fruits=55   (102: 60, 103: 60, 201: 50, 202: 38, 203: 60)
#   pepperjax calibration 'calibration.train.paths=[D/gh-101,D/gh-102,D/gh-103]' \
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
# method.backend jax: emcee's stretch move as one compiled lax.scan ("emcee": the library, same chain).
method:
  _target_: pepperjax.posterior.Emcee
  n_walkers: 24
  n_steps: 1000
  burn: 300
  init: map
  backend: jax
rig: ideal
capture_radius_mm: 15.0
threshold: 0.9
threshold_by_method:
  affine: 0.847000001
  rigid: 0.810000001
touch_rule:
  affine:
    kind: miss_model
    features:
    - visible_fraction
    - extent
    - log_trace
    - log_length
    x_mean:
    - 0.6777854921966976
    - 0.774408925355158
    - 1.2342696603910552
    - -0.5209121790441382
    x_scale:
    - 0.23171774868058304
    - 0.21273315104804913
    - 0.49489775325276353
    - 0.6671388017214994
    intercept: -1.109341025088674
    weights:
    - -0.5513475639630234
    - -0.03972995235146079
    - 0.8346472316838167
    - 0.006272636184510922
    - 0.34230019133070827
    - 0.035467305014776074
    - 0.2700731465422315
    - 0.07584074784745387
    - 0.02436028336655938
    - 0.38023475019449093
    - -0.04696118531628455
    - 0.019975085868396657
    - 0.15575698257883125
    - 0.2839247168678056
    threshold: 0.13972173152979103
    radius_mm: 15.0
  rigid:
    kind: miss_model
    features:
    - visible_fraction
    - extent
    - log_trace
    - log_length
    x_mean:
    - 0.7005656627426999
    - 0.7960938091779733
    - 1.1911013090609357
    - -0.40120800555713626
    x_scale:
    - 0.20336364144764282
    - 0.1890721686947192
    - 0.4118063143957785
    - 0.33510659372455587
    intercept: -1.1869263207369336
    weights:
    - -0.559164764853463
    - -0.01007796600129032
    - 0.872477317930748
    - -0.12470479756377739
    - 0.1754805339287765
    - 0.18602435313271828
    - 0.413764268383653
    - -0.13901364842237898
    - 0.4779053522754373
    - -0.04873594944687718
    - -0.06555458235915675
    - 0.130434814191208
    - 0.04092090501433819
    - -0.40077844522116635
    threshold: 0.17441020096118245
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
    - 1.093916654586792
    - 0.09996050596237183
    - 6.646810531616211
    log_std0:
    - 1.2395373582839966
    - 1.1399327516555786
    - 0.9615437388420105
    weights:
    - -0.796981930732727
    - 0.15174074470996857
    - 0.04333473742008209
    - -0.10009834915399551
    x_mean:
    - 0.670285796352147
    - 0.7747063193847367
    - 1.2365161139588807
    - -0.5186092161555808
    x_scale:
    - 0.23108614312027803
    - 0.2098468255073895
    - 0.6662002805790065
    - 0.653909347306446
    k: 1.0
    max_log_std: 5.0106352940962555
    dof: .inf
    group_edges:
    - -0.5058935577438525
    - 0.23981597379051336
    group_k:
    - 1.1971554587969866
    - 0.9683636738643819
    - 0.8711294861513297
    group_dof:
    - .inf
    - .inf
    - .inf
    tails: mixture
    gross_weight: 0.0
    gross_ratio: 1.0
    group_weight:
    - 0.1
    - 0.16
    - 0.36
    group_ratio:
    - 4.321696457953184
    - 15.644150373271934
    - 4.995728707523686
  rigid:
    kind: scale_model
    features:
    - visible_fraction
    - extent
    - log_trace
    - log_length
    bias_mm:
    - 1.2652379274368286
    - 0.0412752628326416
    - 6.6022491455078125
    log_std0:
    - 1.2213045358657837
    - 1.2656002044677734
    - 1.121627926826477
    weights:
    - -0.9080880284309387
    - 0.03100854903459549
    - 0.13089816272258759
    - 0.15707311034202576
    x_mean:
    - 0.6881516587677725
    - 0.7908420453876853
    - 1.1534069812173922
    - -0.414276725161737
    x_scale:
    - 0.20920354190562204
    - 0.19061252441576443
    - 0.5568476955256463
    - 0.3420703551676035
    k: 1.0
    max_log_std: 5.0106352940962555
    dof: .inf
    group_edges:
    - -0.5477452365560539
    - 0.2785793082659847
    group_k:
    - 1.2439001519364554
    - 0.9689060030965109
    - 0.6979774831332397
    group_dof:
    - .inf
    - .inf
    - .inf
    tails: mixture
    gross_weight: 0.0
    gross_ratio: 1.0
    group_weight:
    - 0.08
    - 0.2
    - 0.6
    group_ratio:
    - 5.978217026693507
    - 16.97626963739875
    - 5.02285672381024
