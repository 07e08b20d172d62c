# pipeline=prototype1: Prototype I's estimator (thesis §3.2.2; pepperjax.prototype1):
# DBSCAN on the whole cloud, each cluster through the pinhole of eq. 3-1/3-2, the cluster with
# most points in the target segment, the SVD fit (eq. 3-4..3-11) with ICP pairs, eq. 3-12.
# The model per test: the lab cylinder (closed) or the greenhouse's half truncated cone
# (80 mm, 50/30 mm top/bottom diameters), by the measurement's metadata target_model.
name: prototype1
registration: icp      # icp: SVD steps on closest-point pairs | cpd: CPD rigid (the improvement)
eps_mm: 15.0           # DBSCAN epsilon (§3.2.2)
min_pts: 10            # DBSCAN minPts (§3.2.2)
icp_max_iter: 200
icp_tol_mm: 1.0e-6
delta_mm: 10.0         # eq. 3-12: cutting point above the fruit's top
