# Stem posterior by MCMC (pepperjax.posterior.stem_posterior with Emcee(...), emcee's
# EnsembleSampler), used by `pepperjax estimate posterior=emcee`.
# Fitted for the IDEAL rig profile (the twin without the real rig's systematic errors; for
# rig=thesis use posterior=laplace_thesis). The discrepancy and the touch-check rule (per CPD
# method) were fitted on training greenhouse scenes (seeds 101, 102; 75 targets each) and
# checked on held-out ones (seeds 201, 202; 144 fitted fruits per CPD method;
# docs/figures/posterior_coverage.md) by
#   pepperjax simulate greenhouse out_dir=D/gh-101 seed=101 n_fruits=75   (also 102, 201, 202)
#   pepperjax calibration 'calibration.train.paths=[D/gh-101,D/gh-102]' \
#     'calibration.test.paths=[D/gh-201,D/gh-202]'
# (its terms.yaml, copied here; the same as the defaults calibration.train.seeds=[101,102],
# test.seeds=[201,202], which simulate the scenes first); rerun that command to refit.
# A ScaleModel's log scale per axis (depth, side, axis of the fruit) is
# log_std0 + weights . (x - x_mean) / x_scale + log k_g, x = the fit's evidence features,
# g its Mondrian group (eta = weights . z between group_edges), dof_g its tails
# (multivariate t). touch_rule: P(miss) = logistic on the same features (their squares and
# products); a fruit is sent to a touch check when P(miss) > threshold (expected cost:
# miss 10, check 1, on out-of-fold training predictions); threshold_by_method: the
# P(capture) rule's thresholds (used only for a method without a touch_rule).
method:               # the strategy (pepperjax.posterior.Emcee), built from its _target_
  _target_: pepperjax.posterior.Emcee
  n_walkers: 24
  n_steps: 1000
  burn: 300
  init: map
rig: ideal
capture_radius_mm: 15.0
threshold: 0.9
threshold_by_method:
  affine: 0.933
  rigid: 0.3613
touch_rule:
  affine:
    kind: miss_model
    features:
    - visible_fraction
    - extent
    - log_trace
    - log_length
    x_mean:
    - 0.6741191015866473
    - 0.760366560458009
    - 1.2412415873609972
    - -0.5084949931475522
    x_scale:
    - 0.22511798044765147
    - 0.21425829873084862
    - 0.4932763261188008
    - 0.5294481533444484
    intercept: -0.36026893334107213
    weights:
    - -0.5912020224769187
    - -0.43967492240031775
    - 0.5924604176295669
    - -0.12985850125026588
    - 0.2741344701118743
    - -0.20520106573244637
    - 0.18540403148697987
    - 0.10144134393334014
    - -0.2999464847442524
    - 0.41450525646769354
    - -0.16003324624582937
    - -0.23908656816414478
    - -0.09075027855521285
    - 0.3004339663385978
    threshold: 0.20100365643262316
    radius_mm: 15.0
  rigid:
    kind: miss_model
    features:
    - visible_fraction
    - extent
    - log_trace
    - log_length
    x_mean:
    - 0.6971739512023872
    - 0.7789938702785594
    - 1.1832848658594266
    - -0.4261395838998574
    x_scale:
    - 0.20046164948545542
    - 0.19212491438111484
    - 0.4331826634944814
    - 0.3568574434972678
    intercept: -0.5454595085141737
    weights:
    - -0.6064145313618756
    - -0.5020670233284257
    - 0.6600036135858894
    - -0.30921820489117485
    - 0.18509624438340816
    - -0.02044399333290812
    - 0.29687725955304983
    - 0.04177265763372777
    - -0.10839541563917802
    - 0.31590064033907655
    - -0.13012202859671093
    - 0.1911764175672243
    - 0.06620429239246226
    - 0.08550601580552852
    threshold: 0.16930714563464996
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
    - 1.1847498416900635
    - 0.17366831004619598
    - 6.656689167022705
    log_std0:
    - 1.2768149375915527
    - 1.223697543144226
    - 1.2249311208724976
    weights:
    - -0.7468360066413879
    - 0.13783572614192963
    - 0.08310552686452866
    - -0.05034716799855232
    x_mean:
    - 0.6713949557551453
    - 0.7624564470840312
    - 1.1965848714026683
    - -0.5026962444346347
    x_scale:
    - 0.22399517334108537
    - 0.21158152541230993
    - 0.5900618377558555
    - 0.5219427886191987
    k: 2.027784699015918
    max_log_std: 5.0106352940962555
    dof: 2.5
    group_edges:
    - -0.4805801339216549
    - 0.1722396566497012
    group_k:
    - 1.1429831800553982
    - 4.051623845263148
    - 2.107610675833385
    group_dof:
    - 3.1299281420368223
    - 2.5
    - 3.1299281420368223
  rigid:
    kind: scale_model
    features:
    - visible_fraction
    - extent
    - log_trace
    - log_length
    bias_mm:
    - 1.405279517173767
    - 0.10144048929214478
    - 6.672514915466309
    log_std0:
    - 1.2402780055999756
    - 1.413650393486023
    - 1.4324722290039062
    weights:
    - -0.8882186412811279
    - -0.23655633628368378
    - 0.09063582867383957
    - 0.33422473073005676
    x_mean:
    - 0.6857455340867664
    - 0.7758404185301958
    - 1.1501952175187407
    - -0.4361024421434399
    x_scale:
    - 0.2070486238462442
    - 0.19093785610950786
    - 0.5915818016341893
    - 0.35857448304021605
    k: 2.123155697432686
    max_log_std: 5.0106352940962555
    dof: 2.5
    group_edges:
    - -0.5535716269899128
    - 0.37694008272277557
    group_k:
    - 1.288320394405873
    - 3.929038947908193
    - 2.123155697432686
    group_dof:
    - 3.9185800697256314
    - 3.9185800697256314
    - 2.5
