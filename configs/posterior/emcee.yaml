# Stem posterior by MCMC (pepperjax.posterior.stem_posterior with Emcee(...), emcee's
# EnsembleSampler), used by `pepperjax estimate posterior=emcee` (columns cp_cov_*,
# p_capture, needs_touch_check). method: the strategy, built from its _target_.
# Fitted for the IDEAL rig profile (the twin without the real rig's systematic errors; for
# rig=thesis use posterior=laplace_thesis, fitted earlier with t tails), with the default target
# pick vision.target=registered (commit a565860). The discrepancy and the touch-check rule (per
# CPD method) were fitted on training greenhouse scenes (seeds 101, 102, 103; 55, 60, 60 targets,
# 172 fitted rows per CPD method) and checked on held-out ones (seeds 201, 202, 203; 50, 38 and 60
# targets, 145 fitted fruits per CPD method; docs/figures/posterior_coverage.md) by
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
  affine: 0.8785000009999999
  rigid: 0.807250001
touch_rule:
  affine:
    kind: miss_model
    features:
    - visible_fraction
    - extent
    - log_trace
    - log_length
    x_mean:
    - 0.6619273301737757
    - 0.7630411734792077
    - 1.2763580226889575
    - -0.5728172092161848
    x_scale:
    - 0.2432700857091201
    - 0.22014489018743594
    - 0.5370560408630354
    - 0.7473740237080297
    intercept: -1.0475400592185093
    weights:
    - -0.8009081888549519
    - 0.09996011607373285
    - 1.0147699003897364
    - -0.08136813834562753
    - 0.36332083252141756
    - -0.015381078945316214
    - 0.2309991490073749
    - 0.09500447115917741
    - 0.013997606288627007
    - 0.35235839798941676
    - -0.05854348825899167
    - -0.3313283231652258
    - -0.060958285421685285
    - 0.29615315710224804
    threshold: 0.1293368700241827
    radius_mm: 15.0
  rigid:
    kind: miss_model
    features:
    - visible_fraction
    - extent
    - log_trace
    - log_length
    x_mean:
    - 0.6994617049909309
    - 0.7914948861194226
    - 1.196641517273851
    - -0.4146134234193187
    x_scale:
    - 0.19484411780104272
    - 0.1935615565663414
    - 0.394783673500579
    - 0.3443466880902679
    intercept: -1.2583442854682674
    weights:
    - -0.7004401017950419
    - 0.09106242418295508
    - 1.0228434233655372
    - -0.11509812597939074
    - 0.10864224428788574
    - 0.22609507614982782
    - 0.5957680873903684
    - -0.10002060935870272
    - 0.5323102800232132
    - 0.07107324836857004
    - -0.05682304672405449
    - 0.16732318187925713
    - -0.034111054453859556
    - -0.40420945509263084
    threshold: 0.07736553413873573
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
    - 1.1170064210891724
    - 0.17837773263454437
    - 6.653257846832275
    log_std0:
    - 1.277854084968567
    - 0.997050404548645
    - 1.1422951221466064
    weights:
    - -0.7683151364326477
    - 0.11375323683023453
    - 0.1271539181470871
    - -0.07103157043457031
    x_mean:
    - 0.655075498732503
    - 0.7616005471472269
    - 1.3012538410594967
    - -0.5746822064167488
    x_scale:
    - 0.24223710674246896
    - 0.21940251733591498
    - 0.6636804489586237
    - 0.739098176841387
    k: 1.0
    max_log_std: 5.0106352940962555
    dof: .inf
    group_edges:
    - -0.5543569216919741
    - 0.21465430823576012
    group_k:
    - 1.312922438227449
    - 0.9951590297106614
    - 0.5607922506359136
    group_dof:
    - .inf
    - .inf
    - .inf
    tails: mixture
    gross_weight: 0.0
    gross_ratio: 1.0
    group_weight:
    - 0.1
    - 0.12
    - 0.52
    group_ratio:
    - 3.3169320909833404
    - 11.208680332423649
    - 5.126523658716177
  rigid:
    kind: scale_model
    features:
    - visible_fraction
    - extent
    - log_trace
    - log_length
    bias_mm:
    - 1.2232829332351685
    - 0.12235734611749649
    - 6.662781238555908
    log_std0:
    - 1.2244497537612915
    - 1.1144590377807617
    - 1.2160743474960327
    weights:
    - -0.8072276711463928
    - 0.35480666160583496
    - 0.11424147337675095
    - -0.18595585227012634
    x_mean:
    - 0.6876171056982254
    - 0.7867242361495853
    - 1.1601591557836544
    - -0.4263708917689543
    x_scale:
    - 0.20113201055033716
    - 0.19464285795065106
    - 0.5402444352634198
    - 0.3499047542233016
    k: 1.0
    max_log_std: 5.0106352940962555
    dof: .inf
    group_edges:
    - -0.5021735801200823
    - 0.27817754965163904
    group_k:
    - 1.1498142039058497
    - 1.0083924007323435
    - 1.2373230167028058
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
    - 0.58
    group_ratio:
    - 3.4231983516832907
    - 15.390201865937593
    - 3.8335451535675684
