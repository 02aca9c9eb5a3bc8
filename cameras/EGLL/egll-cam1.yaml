# EGLL camera 1: mast north of the 27R threshold, looking east down the 27R approach. Intrinsics given as a
# horizontal field of view (fx = fy = (width/2)/tan(hfov/2), principal point at the image centre).
id: egll-cam1
airport: EGLL
runway: 27R
position: {lat_deg: 51.4800, lon_deg: -0.4380, height_m: 35.0}
orientation: {azimuth_deg: 91.5, elevation_deg: 2.7, roll_deg: 0.0}
intrinsics: {width_px: 1920, height_px: 1080, hfov_deg: 20.0}
distortion: [-0.02, 0.0, 0.0, 0.0, 0.0]
fps: 30
