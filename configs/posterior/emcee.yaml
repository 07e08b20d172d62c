# Stem posterior by MCMC (pepperjax.posterior.stem_posterior with Emcee(...), emcee's
# EnsembleSampler), used by `pepperjax estimate posterior=emcee` (columns cp_cov_*,
# p_capture, needs_touch_check). method: the strategy, built from its _target_.
# Fitted for the IDEAL rig profile (the twin without the real rig's systematic errors; for
# rig=thesis use posterior=laplace_thesis, fitted on thesis-rig scenes), with the default target
# pick vision.target=registered and the default glare limit (vision.hotspot_max_area unset: 12000 px
# on this rig, an overexposed leaf is not filled into the fruit's segment). The discrepancy and
# the touch-check rule (per CPD method) were fitted on training greenhouse scenes (seeds 101-105,
# 201-203, 211, 212; 55, 60, 60, 60, 60, 50, 38, 60, 60, 60 targets, 549 fitted rows per CPD
# method) and checked on held-out ones (seeds 221, 222; 60 targets each, 115 fitted fruits per
# CPD method; docs/figures/posterior_coverage.md) by
#   pepperjax simulate greenhouse out_dir=D/gh-221 seed=221 n_fruits=60   (222, 102-105, 203, 211, 212: 60; 101: 55, 201: 50, 202: 38)
#   pepperjax calibration 'calibration.train.paths=[D/gh-101,D/gh-102,D/gh-103,D/gh-104,D/gh-105,D/gh-201,D/gh-202,D/gh-203,D/gh-211,D/gh-212]' \
#     'calibration.test.paths=[D/gh-221,D/gh-222]' calibration.n_emcee=0 \
#     'calibration.features=[visible_fraction,extent,log_trace,log_length,sag,free_top]' \
#     'calibration.touch.features=[visible_fraction,extent,log_trace,log_length,sag,free_top,seg_cover]' \
#     calibration.touch.caught=0.90
# (its terms.yaml, copied here; calibration.n_groups=3, calibration.tails=mixture as in
# configs/calibration.yaml). The features and the touch threshold rule were chosen by
# leave-one-seed-out CV on the training seeds: the same command with calibration.cv_only=true and
# candidates under calibration.cv (docs/figures/posterior_coverage.md). Rerun it to refit.
# (The scenes are seeded per fruit index, so the first k fruits of a larger run are the
# n_fruits=k dataset.)
# A ScaleModel's log scale per axis (depth, side, axis of the fruit) is
# log_std0 + weights . (x - x_mean) / x_scale + log k_g, x = the fit's evidence features,
# g its Mondrian group (eta = weights . z between group_edges). tails: mixture: the error is a
# fit of the fruit, N(b, S), or (probability group_weight w_g) a gross miss, N(b, rho_g^2 S),
# rho_g = group_ratio; S = k_g^2 diag(s^2) + the model covariance; k_g and rho_g make the
# training 50 % and 90 % regions cover exactly (conformal), w_g is the maximum-likelihood weight.
# touch_rule: P(miss) = logistic on its own features (their squares and products); a fruit is
# sent to a touch check when P(miss) > threshold (the fewest checks that catch 90 % of the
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
  affine: 0.828500001
  rigid: 0.886250001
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
    - 0.6858948318663959
    - 0.773422616627435
    - 1.194411291254042
    - -0.45160761198218813
    - 6.634905958032794
    - 0.04128307534759147
    - 0.8827276600882563
    x_scale:
    - 0.20838477400285407
    - 0.2127833570051401
    - 0.43573896087399594
    - 0.4421326007427976
    - 2.5212234972432763
    - 0.030111596762818153
    - 0.06808465718976515
    intercept: -2.7699445283080752
    weights:
    - -0.510475925078235
    - -0.3312400614484348
    - 0.6337390533763362
    - -0.1317953321090831
    - -0.466494813138563
    - -1.0248099694216175
    - -0.08956255302841597
    - 0.34782047452999015
    - -0.02790303761107996
    - 0.11696635124300882
    - -0.05017283348975078
    - -0.047005896239654496
    - 0.3320752902104609
    - 0.026479651354164514
    - -0.09219029316854449
    - 0.46459927154213115
    - -0.08880647111418334
    - -0.2453225323237782
    - 0.6555837734650776
    - 0.12037270004426522
    - 0.016180442062364006
    - 0.015954096562392887
    - -0.21667000939427808
    - 0.21092327097241909
    - -0.06478444152137745
    - 0.29123267384448
    - -0.20482540329889315
    - -0.4696587058578715
    - -0.0209364878231392
    - -0.36292354187896997
    - -0.23750536723408155
    - -0.08471359569133383
    - 0.821197398362738
    - -0.26388865420651575
    - 0.18541499417323767
    threshold: 0.11775378686148646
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
    - 0.6981513816135917
    - 0.7895922562824276
    - 1.166561419188971
    - -0.4069956139996786
    - 6.695987379161033
    - 0.05928930436082632
    - 0.8650792070969328
    x_scale:
    - 0.19587622665244225
    - 0.19633161228211626
    - 0.39647827145728876
    - 0.3480175909144241
    - 2.518413441729707
    - 0.0596612101017344
    - 0.09434273995769736
    intercept: -2.541606936061058
    weights:
    - -0.86097708882406
    - -1.0051609214065433
    - 0.3522677353103323
    - -0.5701922325010776
    - -0.3145925880859354
    - -1.4484662664310903
    - 0.5026991949387593
    - -0.14805460949578353
    - -0.15665866989437485
    - 0.04377811257245104
    - -0.25558705616995003
    - -0.123693563492544
    - 0.18943646100600678
    - -0.7243002724748809
    - 0.22271027167289467
    - 0.0083950530478645
    - 0.20765617636086336
    - -0.08573518830946397
    - 0.26558322774082105
    - -0.376266121680098
    - -0.036622545186989375
    - -0.19187281852523777
    - -0.2463304546724279
    - 0.2826223797952852
    - 0.19309373264584728
    - 0.3562348456519276
    - 0.18335581604482284
    - -0.057765524362643365
    - -0.2061666380460838
    - -0.3350538630741829
    - -0.33702524108600973
    - 0.3596545216883094
    - 0.5623522465598135
    - 0.26034594626236984
    - 0.4657435848105614
    threshold: 0.18661930780548824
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
    - free_top
    bias_mm:
    - 1.484784722328186
    - 0.09864090383052826
    - 6.927379608154297
    log_std0:
    - 1.2096877098083496
    - 1.0416474342346191
    - 1.2744053602218628
    weights:
    - -0.6069347858428955
    - 0.2506173849105835
    - 0.056202054023742676
    - -0.2029268443584442
    - -0.0561014860868454
    - -0.32898807525634766
    x_mean:
    - 0.6772848522518323
    - 0.7738453825453685
    - 1.1784134961062198
    - -0.45795963759794406
    - 6.5088321143412955
    - 0.04176689401438211
    x_scale:
    - 0.21247187784578359
    - 0.21286214309978213
    - 0.5448205552077107
    - 0.49721160722559116
    - 2.5927647698150897
    - 0.03141111799077311
    k: 1.0
    max_log_std: 5.0106352940962555
    dof: .inf
    group_edges:
    - -0.42270749681605885
    - 0.3042305499617642
    group_k:
    - 1.244331440834026
    - 0.9482639177916365
    - 1.3170305163452967
    group_dof:
    - .inf
    - .inf
    - .inf
    tails: mixture
    gross_weight: 0.0
    gross_ratio: 1.0
    group_weight:
    - 0.12
    - 0.1
    - 0.1
    group_ratio:
    - 2.023112070293452
    - 7.481896854652109
    - 6.380898859576344
  rigid:
    kind: scale_model
    features:
    - visible_fraction
    - extent
    - log_trace
    - log_length
    - sag
    - free_top
    bias_mm:
    - 1.5682088136672974
    - 0.09633899480104446
    - 6.903449058532715
    log_std0:
    - 1.1756517887115479
    - 1.1377487182617188
    - 1.3964184522628784
    weights:
    - -0.827821671962738
    - 0.2655467689037323
    - 0.02735212631523609
    - -0.12921833992004395
    - -0.06467245519161224
    - -0.3392831087112427
    x_mean:
    - 0.6857966660623797
    - 0.782944209101966
    - 1.1219264378850706
    - -0.42335329669517147
    - 6.5088321143412955
    - 0.06049232228046574
    x_scale:
    - 0.20164261076519246
    - 0.200091042880571
    - 0.6945690270521817
    - 0.36028410128399974
    - 2.5927647698150897
    - 0.0600555056988035
    k: 1.0
    max_log_std: 5.0106352940962555
    dof: .inf
    group_edges:
    - -0.4690237318290433
    - 0.2584801700445461
    group_k:
    - 1.2567958612369559
    - 0.9587112716406472
    - 1.2610728714910588
    group_dof:
    - .inf
    - .inf
    - .inf
    tails: mixture
    gross_weight: 0.0
    gross_ratio: 1.0
    group_weight:
    - 0.1
    - 0.1
    - 0.1
    group_ratio:
    - 3.075081754578423
    - 13.913445726744655
    - 3.3878959645848408
