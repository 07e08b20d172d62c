# Tapered superellipsoid (pepperjax.shapes.superellipsoid_model): CPD registers the prior-mean shape,
# then shape and pose are fitted together (robust least squares from CPD's start). The shape values
# are the mean of the twin population's fitted shapes (pepperjax.shapes.TWIN_PRIOR; semi-axes and
# length in mm, exponents and taper unitless); docs/fruit_models.md.
defaults:
  - base_superellipsoid   # _target_: pepperjax.shapes.superellipsoid_model
  - _self_
a: 16.76          # depth semi-axis at mid-length, mm
b: 17.83          # lateral semi-axis at mid-length, mm
length: 86.41     # tip to stem end, mm
e1: 0.478         # squareness along the axis (1: elliptic, < 1: flatter ends)
e2: 1.121         # squareness of the cross-section
taper: 0.346      # cross-section scale 1 - taper at the tip, 1 + taper at the stem end
noise_mm: 2.0     # point noise of the fit, mm
loss_scale_mm: 1.5  # Cauchy loss scale, mm (chosen on the development set, seed 1)
n_eff: 30.0       # effective number of independent cluster points (the prior's weight)
# extent term: the fitted stem end and tip may not reach more than the margin past the points'
# soft ends along the axis (one-sided, sd in mm; 0: off). Chosen on the training angle tests
# (seeds 1-3, 343 fits): it cut the mean error from -26 % to -39 % of the cone's (docs/fruit_models.md).
extent_margin_mm: 1.0
extent_sd_mm: 1.0
tol: 1.0e-3       # Levenberg-Marquardt rtol and atol (1e-4 before: the same errors on training, half the time)
# cluster choice: with several DBSCAN clusters of at least this many points and this share of the
# largest, the model is fitted to each and the pipeline fits the one with the lowest fit loss (an
# occluding leaf can outnumber the fruit's points). Chosen on greenhouse training seed 11 (60 scenes):
# it fitted the fruit instead of a leaf in 4 scenes and chose a wrong cluster in none (docs/fruit_models.md).
# Off: 0 (the pipeline fits the largest cluster, as for the cone).
cluster_pick_min_points: 100
cluster_pick_min_share: 0.15
# posterior=laplace: sd (depth, side, axis of the fruit, mm) of the constant discrepancy term added
# to the Laplace posterior of pose and shape, and a factor on that posterior's sds. Fitted on the
# training angle tests through `pepperjax estimate ... posterior=laplace` (seeds 1, 2, 3 with 2, 3,
# 2 fruits and seed 4 with all 10 lab fruits, x 49 poses, 833 fits): the factor 0.935 brings the
# 90 % region's coverage to 89.9 % (0.84 before, fitted without lab fruits 3-9: 87.8 % on these fits);
# an added isotropic discrepancy of 0.5-2 mm (with a smaller factor) did no better per fruit on
# seeds 1-3, so none is added (docs/fruit_models.md).
discrepancy_mm: [0.0, 0.0, 0.0]
posterior_scale: 0.935
grid: 50
delta: 10.0       # cutting point distance above the fruit top, mm
