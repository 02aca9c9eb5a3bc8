# Singapore Changi Airport (WSSS).
# Thresholds of 02L and 02C, elevations, courses and sizes: X-Plane-consistent scenery data, the geometry the
# paper's simulator used (Ali, Pham, Alam: multi-camera aircraft position estimation for digital towers).
# The 20R/20C thresholds follow from length and course (pyproj Geod.fwd); 20R is displaced 740 m.
# ILS: 3.0 deg glide slope and 15 m threshold crossing height are ASSUMED standard ICAO values, not published data.
# Geoid undulation: approximate EGM2008 value near Changi (h_ellipsoid = H_msl + N); no geoid grid is downloaded.
icao: WSSS
name: Singapore Changi
elevation_m: 6.7
geoid_undulation_m: 7.0
runways:
  - designator: 02L
    threshold: {lat_deg: 1.348964, lon_deg: 103.977450, elevation_m: 6.71}   # 22 ft
    course_deg: 23.02
    length_m: 4000
    width_m: 60
    ils: {glide_slope_deg: 3.0, tch_m: 15.0}
    # Modelled on the paper: level at 2500 ft MSL until glide-slope intercept near D7.6 NM, then the glide path.
    approach:
      - {name: D4.0, distance_nm: 4.0, altitude_ft: 1300, kind: at_or_above}
      - {name: FAP, distance_nm: 7.6, altitude_ft: 2500, kind: at}
  - designator: 20R
    threshold: {lat_deg: 1.3760985, lon_deg: 103.9889053, elevation_m: 6.71}
    course_deg: 203.02
    length_m: 4000
    width_m: 60
    displaced_threshold_m: 740
    ils: {glide_slope_deg: 3.0, tch_m: 15.0}
    approach:
      - {name: FAP, distance_nm: 7.6, altitude_ft: 2500, kind: at}
  - designator: 02C
    threshold: {lat_deg: 1.328753, lon_deg: 103.984961, elevation_m: 4.57}   # 15 ft
    course_deg: 23.02
    length_m: 4000
    width_m: 60
    ils: {glide_slope_deg: 3.0, tch_m: 15.0}
    approach:
      - {name: FAP, distance_nm: 7.6, altitude_ft: 2500, kind: at}
  - designator: 20C
    threshold: {lat_deg: 1.3620469, lon_deg: 103.9990165, elevation_m: 4.57}
    course_deg: 203.02
    length_m: 4000
    width_m: 60
    ils: {glide_slope_deg: 3.0, tch_m: 15.0}
    approach:
      - {name: FAP, distance_nm: 7.6, altitude_ft: 2500, kind: at}
