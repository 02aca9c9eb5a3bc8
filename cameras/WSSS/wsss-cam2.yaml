# WSSS camera 2: beside the control tower, the pose the paper's group used in X-Plane; zoomed 8/10 as far as camera 1.
id: wsss-cam2
airport: WSSS
runway: 02L
position: {lat_deg: 1.359, lon_deg: 103.989, height_m: 97.0}
orientation: {azimuth_deg: 209.2, elevation_deg: 1.92, roll_deg: 0.0}
intrinsics: {width_px: 1920, height_px: 1080, fx_px: 4000.0, fy_px: 4000.0}
distortion: [0.0, 0.0, 0.0, 0.0, 0.0]
fps: 30
