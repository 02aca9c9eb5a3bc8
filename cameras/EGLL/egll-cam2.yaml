# EGLL camera 2: on the control tower (87 m above ground), looking east down the 27R approach.
id: egll-cam2
airport: EGLL
runway: 27R
position: {lat_deg: 51.4722, lon_deg: -0.4590, height_m: 110.0}
orientation: {azimuth_deg: 86.5, elevation_deg: 1.9, roll_deg: 0.0}
intrinsics: {width_px: 1920, height_px: 1080, hfov_deg: 22.0}
distortion: [0.0, 0.0, 0.0, 0.0, 0.0]
fps: 30
