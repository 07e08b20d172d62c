# Prototype I's tests (thesis §3.2.3; pepperjax.sim.prototype1): the lab cylinder on a 2-DOF
# manipulator at Table 3-1's set angles, `repeats` tables of one scan per setting, and
# `n_fruits` two-fruit greenhouse scenes (Fig. 3-6/3-7); URG-04LX-UG01, 100 slices at 2.5 mm.
name: prototype1
n_fruits: 1           # greenhouse scenes (two fruits each)
lidar: URG-04LX-UG01
repeats: 5            # Table 3-1 grids (one scan per setting each)
set_angles_deg: [90, 75, 60]
rig: thesis           # ideal | thesis (pepperjax.sim.prototype1.RIGS)
