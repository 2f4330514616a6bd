# Observatory sites as SDSS-V uses them (coordio / the FPS operations software).
# latitude: geodetic, degrees (+N); longitude: degrees East (0..360 or -180..180);
# elevation: metres above the WGS84 ellipsoid.
# weather: defaults used when a caller gives none. temperature C, relative humidity 0-1,
#   pressure hPa; pressure null means "from elevation by the standard barometric formula"
#   p = 1013.25 hPa * exp(-h g M / (T0 R)), g = 9.80665, M = 0.02896968, T0 = 288.16 K,
#   R = 8.314462618 (APO 728.02 hPa, LCO 764.11 hPa).
# field_radius: degrees, the radius within which the focal-plane model is valid (paper Sec. 4).
# scale: default focal plane -> wok scale factor (on-sky dither analysis).
# altitude_limit: degrees, lowest boresight altitude the telescope observes at.
# metrology: folder under config/ with the site's wok metrology.
sites:
  APO:
    name: Apache Point Observatory, Sloan 2.5 m
    latitude: 32.766666667
    longitude: 254.179722
    elevation: 2788.0
    weather: {temperature: 10.0, humidity: 0.5, pressure: null}
    field_radius: 1.5
    scale: 0.9998082
    altitude_limit: 30.0
    metrology: apo
  LCO:
    name: Las Campanas Observatory, du Pont 2.5 m
    latitude: -29.01597
    longitude: 289.307920
    elevation: 2380.0
    weather: {temperature: 10.0, humidity: 0.5, pressure: null}
    field_radius: 1.1
    scale: 0.9999588
    altitude_limit: 30.0
    metrology: lco
