# Stem posterior by MCMC (pepperjax.posterior.stem_posterior with Emcee(...), emcee's
# EnsembleSampler), used by `pepperjax estimate posterior=emcee` (columns cp_cov_*,
# p_capture, needs_touch_check). method: the strategy, built from its _target_.
# Fitted for the IDEAL rig profile (the twin without the real rig's systematic errors; for
# rig=thesis use posterior=laplace_thesis, fitted on thesis-rig scenes), with the default target
# pick vision.target=registered (commit a565860). The discrepancy and the touch-check rule (per
# CPD method) were fitted on training greenhouse scenes (seeds 101, 102, 103, 104, 105; 55, 60, 60, 60, 60 targets,
# 290 fitted rows per CPD method) and checked on held-out ones (seeds 201, 202, 203; 50, 38 and 60
# targets, 145 fitted fruits per CPD method; docs/figures/posterior_coverage.md) by
#   pepperjax simulate greenhouse out_dir=D/gh-101 seed=101 n_fruits=55   (102: 60, 103: 60, 104: 60, 105: 60, 201: 50, 202: 38, 203: 60)
#   pepperjax calibration 'calibration.train.paths=[D/gh-101,D/gh-102,D/gh-103,D/gh-104,D/gh-105]' \
#     'calibration.test.paths=[D/gh-201,D/gh-202,D/gh-203]' calibration.n_emcee=0 \
#     'calibration.touch.features=[visible_fraction,extent,log_trace,log_length,log_shift,explained,kept]'
# (its terms.yaml, copied here; calibration.n_groups=3, calibration.tails=mixture as in
# configs/calibration.yaml; the touch rule's features chosen by leave-one-seed-out CV on the
# training seeds, docs/figures/posterior_coverage.md); rerun that command to refit. (The scenes are seeded per fruit index,
# so the first k fruits of a larger run are the n_fruits=k dataset.)
# A ScaleModel's log scale per axis (depth, side, axis of the fruit) is
# log_std0 + weights . (x - x_mean) / x_scale + log k_g, x = the fit's evidence features,
# g its Mondrian group (eta = weights . z between group_edges). tails: mixture: the error is a
# fit of the fruit, N(b, S), or (probability group_weight w_g) a gross miss, N(b, rho_g^2 S),
# rho_g = group_ratio; S = k_g^2 diag(s^2) + the model covariance; k_g and rho_g make the
# training 50 % and 90 % regions cover exactly (conformal), w_g is the maximum-likelihood weight.
# touch_rule: P(miss) = logistic on its own features (their squares and products); a fruit is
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
  affine: 0.831250001
  rigid: 0.751000001
touch_rule:
  affine:
    kind: miss_model
    features:
    - visible_fraction
    - extent
    - log_trace
    - log_length
    - log_shift
    - explained
    - kept
    x_mean:
    - 0.6758565628768962
    - 0.7747879471352316
    - 1.2398368616198847
    - -0.5160943832709431
    - 2.2417685874399873
    - 0.969761014424094
    - 0.9084959373303504
    x_scale:
    - 0.22576571484966892
    - 0.21349344217660615
    - 0.4982414852343196
    - 0.632944654358219
    - 0.5516489467565046
    - 0.06668401401409686
    - 0.1425669808365063
    intercept: -1.46249059194618
    weights:
    - -0.7755809166169312
    - -0.38689220975426347
    - 0.7282134406725244
    - 0.07665893182430587
    - 0.92876523763024
    - 0.4802965440712422
    - -0.26380807238727483
    - 0.31411774423456373
    - 0.019563943434559018
    - 0.18382919541297726
    - -0.054234070476474015
    - 0.06926438660850982
    - -0.2475542816327778
    - -0.26728422452008666
    - 0.06612813503128384
    - 0.496420581264062
    - -0.07001024341689875
    - -0.07217667084126453
    - -0.32393411921059373
    - -0.07712015826784081
    - -0.2300175477546576
    - 0.22730551421033218
    - -0.2740146596914057
    - 0.3168023188159363
    - -0.19246518036651056
    - 0.17581244809527002
    - -0.23596705245493732
    - 0.19260249277397085
    - 0.20429727456036256
    - 0.06999355182714367
    - -0.5305463464330171
    - -0.21158023567605982
    - 0.6354317730660183
    - 0.07813954267990009
    - -0.08199456051576227
    threshold: 0.13153180574793405
    radius_mm: 15.0
  rigid:
    kind: miss_model
    features:
    - visible_fraction
    - extent
    - log_trace
    - log_length
    - log_shift
    - explained
    - kept
    x_mean:
    - 0.7001772989191586
    - 0.7985952263449906
    - 1.1880192408677688
    - -0.4045244183170001
    - 1.9925471902260192
    - 0.9786868344711408
    - 0.9094766388205904
    x_scale:
    - 0.1933933215062589
    - 0.19130608531450058
    - 0.40425507537542893
    - 0.3382314155048648
    - 0.541029365972424
    - 0.03544600284397902
    - 0.14125452238677222
    intercept: -2.2262239324437294
    weights:
    - -0.49606948948247526
    - -0.44022163098854844
    - 0.8746189427000783
    - -0.20181393524751357
    - 0.128997394705175
    - 0.15776346620756374
    - -0.2523623980914815
    - -0.3682815176565884
    - 0.4170609564263059
    - 0.014175313265320549
    - 0.10855891744528567
    - 0.04682818464016364
    - -0.39660083488699865
    - -0.4297388246043413
    - 0.26646312269041456
    - 0.30128712442606503
    - -0.12142219196830557
    - 0.2695506518944579
    - -0.22739014041340821
    - -0.10512879000255321
    - 0.07944170194733736
    - 0.1186239474525565
    - -0.28876883529415726
    - -0.12287935268426455
    - -0.2999776563833192
    - -0.24735219544627657
    - -0.0682568786614115
    - 0.19456880382695083
    - -0.0023424852777367555
    - 0.4842600166574448
    - 0.5163803974542551
    - -0.27378907280119635
    - 0.4735476341683904
    - -0.02488569680041316
    - 0.2375947646637968
    threshold: 0.12052349732958836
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
    - 1.2901631593704224
    - 0.08776312321424484
    - 6.607264995574951
    log_std0:
    - 1.266366720199585
    - 1.0173735618591309
    - 1.0107594728469849
    weights:
    - -0.7542386651039124
    - 0.23535174131393433
    - 0.11813995987176895
    - -0.13871777057647705
    x_mean:
    - 0.6653865010622652
    - 0.7717456955531458
    - 1.2510400066331855
    - -0.5296040205880529
    x_scale:
    - 0.2324184166905078
    - 0.2151142880827216
    - 0.6176848190647366
    - 0.6733569853701357
    k: 1.0
    max_log_std: 5.0106352940962555
    dof: .inf
    group_edges:
    - -0.4709521924812364
    - 0.19461071187567974
    group_k:
    - 1.2447591265699305
    - 1.0787831246433779
    - 1.1046365864357455
    group_dof:
    - .inf
    - .inf
    - .inf
    tails: mixture
    gross_weight: 0.0
    gross_ratio: 1.0
    group_weight:
    - 0.08
    - 0.18
    - 0.16
    group_ratio:
    - 5.7576481669403154
    - 7.142309931112884
    - 5.872101207467584
  rigid:
    kind: scale_model
    features:
    - visible_fraction
    - extent
    - log_trace
    - log_length
    bias_mm:
    - 1.4024487733840942
    - 0.05400947108864784
    - 6.608349323272705
    log_std0:
    - 1.2284302711486816
    - 1.0998427867889404
    - 1.1318621635437012
    weights:
    - -0.8016178011894226
    - 0.6860931515693665
    - 0.08442419022321701
    - -0.5140280723571777
    x_mean:
    - 0.6912730838372283
    - 0.7939353665181614
    - 1.1326272978052343
    - -0.41561070596559696
    x_scale:
    - 0.19788747196450193
    - 0.1924501016099576
    - 0.6965891929847559
    - 0.34381166168853283
    k: 1.0
    max_log_std: 5.0106352940962555
    dof: .inf
    group_edges:
    - -0.4613308911689727
    - 0.2328503320181669
    group_k:
    - 1.2015900927921255
    - 1.0263098482315955
    - 0.7164878725731241
    group_dof:
    - .inf
    - .inf
    - .inf
    tails: mixture
    gross_weight: 0.0
    gross_ratio: 1.0
    group_weight:
    - 0.1
    - 0.28
    - 0.46
    group_ratio:
    - 3.9517982537647924
    - 8.968005514544382
    - 6.728503308582584
