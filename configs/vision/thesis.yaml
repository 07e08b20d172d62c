# Fruit detection (thesis §2.2.3, Appendix A); fields of pepperjax.vision.VisionParams.
# Pixel sizes refer to 1280 x 720 and scale with the image.
background_gray: 0.1
background_open_radius: 5.0
background_min_area: 2000.0
hotspot_gray: 0.85
hotspot_dilate: 11.0
hotspot_max_area: null  # px; a larger glare region is an overexposed object (a leaf near the LED), not filled, not fruit; null: 12000, rig=thesis: every region filled (thesis); .inf: every region filled
s_low: 0.5
s_high: 1.0
min_area_px: 7000.0
open_radius: 10.0
row_tolerance_px: 30.0
column_tolerance_px: 20.0
height_window_mm: 21.0
inpaint: biharmonic     # biharmonic | ns | telea
inpaint_radius: 5.0
centre_row_px: null     # registration row (px at 720 high); null: the rig profile's (rig=thesis: 360, the code's cam_center), else cc_y
target: registered      # registered: nearest the logged registered centroid (none logged: centre row) | centre_row: nearest the centre row
