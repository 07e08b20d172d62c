# Coherent Point Drift. method: a name of `strategies`, or both (affine and rigid, as the thesis
# compared), or all.
method: both
w: 0.1
max_iter: 30
tol: 1.0e-5
batch_size: 1          # > 1: vmapped batches of registrations (for a GPU); 1 is faster on a CPU
coarse_stride: 1       # > 1 with coarse_iter > 0: the first coarse_iter iterations on every
coarse_iter: 0         # coarse_stride-th point (approximate; grid 100: 4 and 20 ~ grid-50 cost)
strategies:            # the M-step of each method name (a pepperjax.cpd.MStep; add your own here)
  affine:
    _target_: pepperjax.cpd.Affine
  rigid:
    _target_: pepperjax.cpd.Rigid
