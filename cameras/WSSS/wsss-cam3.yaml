# WSSS camera 3 (added with `towerkit camera add`): a mast 600 m before the 02L threshold and 900 m left (west) of
# the centreline, looking down the approach. Its wide baseline to cameras 1 and 2 (about 2 km, across the approach)
# constrains range at 8-10 NM, where cameras 1 and 2 see the aircraft from nearly the same direction.
id: wsss-cam3
airport: WSSS
runway: 02L
position: {lat_deg: 1.347153, lon_deg: 103.967899, height_m: 40.0}
orientation: {azimuth_deg: 194.0, elevation_deg: 2.8, roll_deg: 0.0}
intrinsics: {width_px: 1920, height_px: 1080, fx_px: 4500.0, fy_px: 4500.0}
distortion: [0.0, 0.0, 0.0, 0.0, 0.0]
fps: 30
