"""GPS fixes (WGS-84 latitude, longitude, altitude) in a local metric frame: east and north [m] on the plane
tangent to the ellipsoid at the first fix (ECEF -> ENU, exact on that plane). The plane leaves the curved surface
by d^2 / 2R (8 cm at 1 km), but horizontally a point d away lies about d^3 / (6 R^2) short of its distance along
the ground: 4 um at 1 km, under 1 mm within 6 km of the first fix, 6 cm at 25 km; an altitude error h moves it about
h d / R sideways (1.6 mm for 10 m at 1 km). The altitude counts: 0.001 deg north is (M + h) pi / 180 000 m."""

from __future__ import annotations

import numpy as np

A = 6378137.0  # WGS-84 semi-major axis [m]
F = 1 / 298.257223563  # WGS-84 flattening
E2 = F * (2 - F)  # first eccentricity squared


def ecef(lat_deg: np.ndarray, lon_deg: np.ndarray, alt_m: np.ndarray) -> np.ndarray:
    """Earth-centred, earth-fixed coordinates (N, 3) [m] of geodetic points."""
    lat, lon = np.deg2rad(lat_deg), np.deg2rad(lon_deg)
    n = A / np.sqrt(1 - E2 * np.sin(lat) ** 2)  # the prime vertical's radius of curvature
    return np.column_stack([(n + alt_m) * np.cos(lat) * np.cos(lon), (n + alt_m) * np.cos(lat) * np.sin(lon),
                            (n * (1 - E2) + alt_m) * np.sin(lat)])


def east_north(lat_deg: np.ndarray, lon_deg: np.ndarray, alt_m: np.ndarray) -> np.ndarray:
    """The fixes' east and north (N, 2) [m] on the tangent plane at the first fix (a NaN altitude taken as 0)."""
    lat_deg, lon_deg = np.asarray(lat_deg, float), np.asarray(lon_deg, float)
    alt = np.nan_to_num(np.asarray(alt_m, float), nan=0.0)
    p = ecef(lat_deg, lon_deg, alt)
    d = p - p[0]
    lat0, lon0 = np.deg2rad(lat_deg[0]), np.deg2rad(lon_deg[0])
    east = np.array([-np.sin(lon0), np.cos(lon0), 0.0])
    north = np.array([-np.sin(lat0) * np.cos(lon0), -np.sin(lat0) * np.sin(lon0), np.cos(lat0)])
    return np.column_stack([d @ east, d @ north])
