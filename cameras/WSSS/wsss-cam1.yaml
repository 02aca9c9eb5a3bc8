# WSSS camera 1: the pose the paper's group used in X-Plane (near the 02L/20R runway, looking down the 02L approach).
# Focal length chosen so a B737-800 (34.3 m span) is about 9 px wide at 10 NM.
id: wsss-cam1
airport: WSSS
runway: 02L
position: {lat_deg: 1.355, lon_deg: 103.984, height_m: 24.9}
orientation: {azimuth_deg: 207.3, elevation_deg: 2.5, roll_deg: 0.0}
intrinsics: {width_px: 1920, height_px: 1080, fx_px: 5000.0, fy_px: 5000.0}
distortion: [0.0, 0.0, 0.0, 0.0, 0.0]
fps: 30
