# Stem posterior by MCMC (pepperjax.posterior.stem_posterior with Emcee(...), emcee's
# EnsembleSampler), used by `pepperjax estimate posterior=emcee` (columns cp_cov_*,
# p_capture, needs_touch_check). method: the strategy, built from its _target_.
# Fitted for the IDEAL rig profile (the twin without the real rig's systematic errors; for
# rig=thesis use posterior=laplace_thesis, fitted on thesis-rig scenes), with the default target
# pick vision.target=registered. The discrepancy and the touch-check rule (per CPD method) were
# fitted on training greenhouse scenes (seeds 101-105 and 201-203; 55, 60, 60, 60, 60, 50, 38, 60
# targets, 435 fitted rows per CPD method) and checked on held-out ones (seeds 211, 212; 60
# targets each, 117 fitted fruits per CPD method; docs/figures/posterior_coverage.md) by
#   pepperjax simulate greenhouse out_dir=D/gh-211 seed=211 n_fruits=60   (212, 102-105, 203: 60; 101: 55, 201: 50, 202: 38)
#   pepperjax calibration 'calibration.train.paths=[D/gh-101,D/gh-102,D/gh-103,D/gh-104,D/gh-105,D/gh-201,D/gh-202,D/gh-203]' \
#     'calibration.test.paths=[D/gh-211,D/gh-212]' calibration.n_emcee=0 \
#     'calibration.features=[visible_fraction,extent,log_trace,log_length,sag]' \
#     'calibration.touch.features=[visible_fraction,extent,log_trace,log_length,sag,free_top,seg_cover]' \
#     calibration.touch.caught=0.92
# (its terms.yaml, copied here; calibration.n_groups=3, calibration.tails=mixture as in
# configs/calibration.yaml; the features and the touch threshold rule chosen by leave-one-seed-out
# CV on the training seeds, docs/figures/posterior_coverage.md); rerun that command to refit.
# (The scenes are seeded per fruit index, so the first k fruits of a larger run are the
# n_fruits=k dataset.)
# A ScaleModel's log scale per axis (depth, side, axis of the fruit) is
# log_std0 + weights . (x - x_mean) / x_scale + log k_g, x = the fit's evidence features,
# g its Mondrian group (eta = weights . z between group_edges). tails: mixture: the error is a
# fit of the fruit, N(b, S), or (probability group_weight w_g) a gross miss, N(b, rho_g^2 S),
# rho_g = group_ratio; S = k_g^2 diag(s^2) + the model covariance; k_g and rho_g make the
# training 50 % and 90 % regions cover exactly (conformal), w_g is the maximum-likelihood weight.
# touch_rule: P(miss) = logistic on its own features (their squares and products); a fruit is
# sent to a touch check when P(miss) > threshold (the fewest checks that catch 92 % of the
# out-of-fold training misses); threshold_by_method: the P(capture) rule's thresholds (used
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
  affine: 0.885750001
  rigid: 0.8925000009999999
touch_rule:
  affine:
    kind: miss_model
    features:
    - visible_fraction
    - extent
    - log_trace
    - log_length
    - sag
    - free_top
    - seg_cover
    x_mean:
    - 0.6775220040622885
    - 0.7730800545214938
    - 1.2416369963408669
    - -0.4993110895527317
    - 6.261911754277712
    - 0.04456831698767183
    - 0.821594450980037
    x_scale:
    - 0.22113549112543124
    - 0.21235328005314485
    - 0.49907801547403924
    - 0.5727784203394211
    - 2.883224458532362
    - 0.0394880325216603
    - 0.13815314233196166
    intercept: -2.360136965358797
    weights:
    - -0.4922474630538359
    - -0.23016926866924667
    - 0.6182188353771679
    - -0.33390114929843673
    - -1.040353157316196
    - -1.1764026205412892
    - 0.047966165327999466
    - 0.3139126169577129
    - -0.013441605596882242
    - -0.14764170673915444
    - 0.20712377851633426
    - -0.3828166250814143
    - 0.007639254175141565
    - 0.03390168614611374
    - -0.19015872094620598
    - 0.36856947366778775
    - -0.2787016743213478
    - -0.2627290722189991
    - 0.36526079324880545
    - -0.08936573563730078
    - -0.30720590128881986
    - -0.02694482723493957
    - -0.3593697530681057
    - 0.0014172771291480494
    - -0.060047949815803
    - 0.0515560902881574
    - 0.16536773660543155
    - -0.42290487397484616
    - -0.0672816837181325
    - -0.31865970284340284
    - -0.5043515321022467
    - 0.7446415654304019
    - 1.2684238712045643
    - -0.24959050346414796
    - 0.03217905028513806
    threshold: 0.180154348356507
    radius_mm: 15.0
  rigid:
    kind: miss_model
    features:
    - visible_fraction
    - extent
    - log_trace
    - log_length
    - sag
    - free_top
    - seg_cover
    x_mean:
    - 0.70085677056307
    - 0.797400294420364
    - 1.1844935934350451
    - -0.403835778901272
    - 6.320614014552327
    - 0.06658629994426016
    - 0.796682316787991
    x_scale:
    - 0.19268941467311335
    - 0.18981095625755787
    - 0.40074335707573716
    - 0.33879433203421916
    - 2.88000645029275
    - 0.06776092059103923
    - 0.17606812691798407
    intercept: -2.6381496089528715
    weights:
    - -0.5733359072122847
    - -0.629788819435315
    - 0.45445621690522314
    - -0.28955776318516435
    - -0.6398751909130166
    - -1.2625944714066262
    - -0.22725510355105058
    - -0.21302964550329131
    - 0.08225919763000646
    - 0.3851194298251086
    - -0.43662209028239235
    - -0.161907580554736
    - 0.2029669255526198
    - -0.5952733660499301
    - 0.48046396802641556
    - -0.039525422850209616
    - 0.1413710024788963
    - -0.14220554839665978
    - 0.26760434374595937
    - 0.032063300470835804
    - 0.008998584528607871
    - -0.08716264997384046
    - -0.1690291179258575
    - 0.07918281583073611
    - 0.15306672301232005
    - -0.028886132243708805
    - 0.1429380719571341
    - 0.07709182906776345
    - -0.07491238739592958
    - -0.2021373028829081
    - -0.28703273630080184
    - 1.2955473615681914
    - 0.5270276426827447
    - -0.31527657134584036
    - 0.3275847773078009
    threshold: 0.16750349206330795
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
    - sag
    bias_mm:
    - 1.2291339635849
    - 0.09836702793836594
    - 6.7535719871521
    log_std0:
    - 1.3249499797821045
    - 1.0649720430374146
    - 0.9807698130607605
    weights:
    - -0.38055258989334106
    - -0.07144530117511749
    - 0.050641026347875595
    - -0.05138419568538666
    - -0.41471409797668457
    x_mean:
    - 0.6682028653919487
    - 0.7698896796735171
    - 1.2573440807853826
    - -0.5160522051282159
    - 6.179581513993136
    x_scale:
    - 0.22772952584949277
    - 0.21495665821714605
    - 0.5999013467437012
    - 0.621687187248264
    - 2.911921470228499
    k: 1.0
    max_log_std: 5.0106352940962555
    dof: .inf
    group_edges:
    - -0.44606101190435876
    - 0.18254564917126367
    group_k:
    - 1.2754958631023787
    - 1.0277320996970123
    - 1.053354838667604
    group_dof:
    - .inf
    - .inf
    - .inf
    tails: mixture
    gross_weight: 0.0
    gross_ratio: 1.0
    group_weight:
    - 0.06
    - 0.12
    - 0.32
    group_ratio:
    - 2.999866722999574
    - 9.391387864936933
    - 4.6048344716959955
  rigid:
    kind: scale_model
    features:
    - visible_fraction
    - extent
    - log_trace
    - log_length
    - sag
    bias_mm:
    - 1.273747205734253
    - 0.12222473323345184
    - 6.752239227294922
    log_std0:
    - 1.3190128803253174
    - 1.1552537679672241
    - 1.148699164390564
    weights:
    - -0.1437573879957199
    - 0.08033067733049393
    - 0.09817897528409958
    - -0.4206686317920685
    - -0.6236434578895569
    x_mean:
    - 0.6905703546331099
    - 0.7902833414711624
    - 1.1462095760796924
    - -0.4196485255512304
    - 6.179581513993136
    x_scale:
    - 0.19835642427816544
    - 0.19330318240098165
    - 0.644557674424937
    - 0.34948084636992804
    - 2.911921470228499
    k: 1.0
    max_log_std: 5.0106352940962555
    dof: .inf
    group_edges:
    - -0.518756163747472
    - 0.29585273893548575
    group_k:
    - 1.167755681212698
    - 0.974183871282781
    - 0.734593577725658
    group_dof:
    - .inf
    - .inf
    - .inf
    tails: mixture
    gross_weight: 0.0
    gross_ratio: 1.0
    group_weight:
    - 0.14
    - 0.12
    - 0.54
    group_ratio:
    - 2.900815355220876
    - 6.205233050208343
    - 4.859563879817771
