# London Heathrow (EGLL), runway 09L/27R only: a west-east layout at 51.5 N, far from the equator, to make the
# multi-airport path real.
# Source: SkyVector airport page for EGLL (as quoted in public trajectory-analysis code): 09L threshold
# N51 28.65' W0 29.10', 27R threshold N51 28.66' W0 26.00', 3902 x 50 m, elevations 79 / 78 ft. Courses are the
# geodesic azimuths between the two thresholds (pyproj Geod.inv), which is what the reciprocal check verifies.
# ILS 3.0 deg / 15 m TCH are assumed standard values. Approach profile: modelled (level 3000 ft MSL until the
# glide-slope intercept near D9.0), not the published procedure.
# Geoid undulation: approximate EGM2008 value for west London.
icao: EGLL
name: London Heathrow
elevation_m: 25.3
geoid_undulation_m: 45.7
runways:
  - designator: 27R
    threshold: {lat_deg: 51.477667, lon_deg: -0.433333, elevation_m: 23.77}   # 78 ft
    course_deg: 269.72
    length_m: 3902
    width_m: 50
    ils: {glide_slope_deg: 3.0, tch_m: 15.0}
    approach:
      - {name: FAP, distance_nm: 9.0, altitude_ft: 3000, kind: at}
  - designator: 09L
    threshold: {lat_deg: 51.4775, lon_deg: -0.485, elevation_m: 24.08}   # 79 ft
    course_deg: 89.68
    length_m: 3902
    width_m: 50
    ils: {glide_slope_deg: 3.0, tch_m: 15.0}
    approach:
      - {name: FAP, distance_nm: 9.0, altitude_ft: 3000, kind: at}
