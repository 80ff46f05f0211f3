//! Latitude/longitude to a local east-north frame in metres, and back.
//!
//! A local tangent plane at the origin with the WGS-84 radii of curvature
//! there (meridional `M` for north, prime-vertical `N cos(lat)` for east).
//! Over a building (a few hundred metres) its error is far below a
//! centimetre, well under the ground truth's own.

use magloc_shared::format::trace::Geodetic;

const A: f64 = 6_378_137.0; // WGS-84 semi-major axis, m
const E2: f64 = 6.694_379_990_14e-3; // first eccentricity squared

fn radii(lat0_deg: f64) -> (f64, f64) {
    let phi = lat0_deg.to_radians();
    let s = phi.sin();
    let w = (1.0 - E2 * s * s).sqrt();
    let m = A * (1.0 - E2) / (w * w * w);
    let n = A / w;
    (m, n * phi.cos())
}

/// East and north metres of `(lat, lon)` from `origin`.
pub fn to_local(origin: Geodetic, lat: f64, lon: f64) -> [f64; 2] {
    let (m, n_cos) = radii(origin.lat);
    [
        (lon - origin.lon).to_radians() * n_cos,
        (lat - origin.lat).to_radians() * m,
    ]
}

/// The inverse of [`to_local`].
pub fn to_geodetic(origin: Geodetic, east: f64, north: f64) -> Geodetic {
    let (m, n_cos) = radii(origin.lat);
    Geodetic {
        lat: origin.lat + (north / m).to_degrees(),
        lon: origin.lon + (east / n_cos).to_degrees(),
    }
}

/// The default origin of a recording: its first reference point, floored to
/// a 0.001 degree grid, so that recordings made in one building share a frame
/// without being told (pass an explicit origin for buildings on a grid line).
pub fn grid_origin(lat: f64, lon: f64) -> Geodetic {
    Geodetic {
        lat: (lat * 1000.0).floor() / 1000.0,
        lon: (lon * 1000.0).floor() / 1000.0,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn round_trip_and_scale() {
        let o = Geodetic {
            lat: 49.461,
            lon: 11.110,
        };
        let p = to_local(o, 49.461316433032, 11.110964442580);
        let back = to_geodetic(o, p[0], p[1]);
        assert!((back.lat - 49.461316433032).abs() < 1e-11);
        assert!((back.lon - 11.110964442580).abs() < 1e-11);
        // One thousandth of a degree of latitude is about 111.2 m at 49 N.
        let d = to_local(o, 49.462, 11.110);
        assert!((d[1] - 111.2).abs() < 0.3, "{d:?}");
        // ... and of longitude about 72.6 m.
        let d = to_local(o, 49.461, 11.111);
        assert!((d[0] - 72.6).abs() < 0.3, "{d:?}");
    }
}
