# Stem posterior by the Laplace approximation (pepperjax.posterior.stem_posterior with
# Laplace()), used by `pepperjax estimate posterior=laplace_thesis` (columns cp_cov_*, p_capture,
# needs_touch_check). method: the strategy, built from its _target_.
# Fitted for the THESIS rig profile (configs/rig/thesis.yaml: extrinsics, LIDAR and fruit-shape
# errors of the real rig); use with `pepperjax estimate rig=thesis posterior=laplace_thesis`.
# The same model form as laplace.yaml (ideal rig): mixture tails, 3 Mondrian groups. Fitted per CPD
# method on training thesis-rig greenhouse scenes (seeds 311, 312, 313; 40 targets each, 119 fitted
# fruits per CPD method) and checked once on held-out ones (seeds 321, 322; 40 each, 80 fitted
# fruits per CPD method; pre-registered; docs/rig_profiles.md) by
#   python -c "from pepperjax.sim.scenes import greenhouse; greenhouse('D/gh-311', seed=311,
#              n_fruits=40, rig='thesis', n_jobs=1)"   (also 312, 313, 321, 322)
#   pepperjax calibration calibration.rig=thesis 'calibration.train.paths=[D/gh-311,D/gh-312,D/gh-313]' \
#     'calibration.test.paths=[D/gh-321,D/gh-322]' calibration.n_emcee=0
# (its terms.yaml, copied here; calibration.n_groups=3, calibration.tails=mixture as in
# configs/calibration.yaml); rerun that command to refit. Held out: the 90 % region covers the
# truth in 86 % (affine) / 85 % (rigid) of 80 fruits, the 50 % region 48 % / 50 %.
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
rig: thesis
capture_radius_mm: 15.0
threshold: 0.9
threshold_by_method:
  affine: 0.899750001
  rigid: 0.811500001
touch_rule:
  affine:
    kind: miss_model
    features:
    - visible_fraction
    - extent
    - log_trace
    - log_length
    x_mean:
    - 0.6517880224041361
    - 0.7575700366992232
    - 1.5490725141645612
    - -0.6556819291224255
    x_scale:
    - 0.22596313940299925
    - 0.2210609827572883
    - 0.507491295699293
    - 0.7207921118856169
    intercept: -0.9405516630039041
    weights:
    - -0.16362899817036153
    - 0.1922086570302415
    - 0.8115095859613805
    - -0.18579003603589203
    - 0.015190521368656654
    - 0.028613870031443583
    - 0.13806762380642287
    - 0.08170367908555741
    - 0.06595774112774781
    - 0.2713552604979627
    - 0.06489746838175434
    - 0.3440470368175538
    - 0.22242581703264347
    - 0.22257645216545233
    threshold: 0.12324443293955464
    radius_mm: 15.0
  rigid:
    kind: miss_model
    features:
    - visible_fraction
    - extent
    - log_trace
    - log_length
    x_mean:
    - 0.691012977809275
    - 0.7975253487453847
    - 1.4874029202104204
    - -0.4848148232765855
    x_scale:
    - 0.1900042048503582
    - 0.19126900774789343
    - 0.43565138996200065
    - 0.34284420903764495
    intercept: -1.5036165180582144
    weights:
    - -0.34331237237437107
    - 0.3936127383282905
    - 0.8014212985837195
    - -0.030339231082582657
    - 0.2554218426417057
    - 0.2413718870593293
    - 0.25641739140995634
    - -0.28703954185705033
    - 0.7004237977956973
    - 0.11744443037178248
    - 0.10969381288214161
    - 0.3040184743789408
    - 0.3342770070855647
    - -0.25648433236115237
    threshold: 0.1798876779876363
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
    - -0.4703594446182251
    - -0.8329566717147827
    - 8.72961139678955
    log_std0:
    - 1.9038808345794678
    - 1.2297853231430054
    - 1.3593335151672363
    weights:
    - -0.7180739641189575
    - 0.568287193775177
    - 0.14362357556819916
    - -0.20078620314598083
    x_mean:
    - 0.6537496515193756
    - 0.7666499873602833
    - 1.4778145440433688
    - -0.6317788718314603
    x_scale:
    - 0.2294694263051548
    - 0.2201955119872151
    - 0.6520594973923021
    - 0.7016328356288163
    k: 1.0
    max_log_std: 5.0106352940962555
    dof: .inf
    group_edges:
    - -0.25370250023333474
    - 0.025476730192720922
    group_k:
    - 1.2507973302506419
    - 1.1266387270418323
    - 0.7563790531612675
    group_dof:
    - .inf
    - .inf
    - .inf
    tails: mixture
    gross_weight: 0.0
    gross_ratio: 1.0
    group_weight:
    - 0.06
    - 0.24
    - 0.46
    group_ratio:
    - 3.2866916682818417
    - 8.723461066663505
    - 3.79454939990357
  rigid:
    kind: scale_model
    features:
    - visible_fraction
    - extent
    - log_trace
    - log_length
    bias_mm:
    - -0.25378018617630005
    - -0.8840777277946472
    - 8.670426368713379
    log_std0:
    - 1.9243791103363037
    - 1.4318995475769043
    - 1.48043692111969
    weights:
    - -0.6977761387825012
    - 1.1183615922927856
    - 0.11391907185316086
    - -0.7621249556541443
    x_mean:
    - 0.6831813294037995
    - 0.7916156714043678
    - 1.4510877899562202
    - -0.49661830438015836
    x_scale:
    - 0.1946322505313358
    - 0.19891329204971586
    - 0.5563794441187228
    - 0.35584509611817156
    k: 1.0
    max_log_std: 5.0106352940962555
    dof: .inf
    group_edges:
    - -0.2875530680258408
    - 0.15531962543628997
    group_k:
    - 0.7142357959462425
    - 1.1626542668873272
    - 0.7951326883410648
    group_dof:
    - .inf
    - .inf
    - .inf
    tails: mixture
    gross_weight: 0.0
    gross_ratio: 1.0
    group_weight:
    - 0.8
    - 0.14
    - 0.5
    group_ratio:
    - 1.755621757884768
    - 5.999512132228641
    - 6.019367564764977
