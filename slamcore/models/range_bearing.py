"""Range-bearing measurement of 2-D point landmarks, with the sensor mounted at an offset on the vehicle.

h(s, m) = (|m - p|, atan2(m_y - p_y, m_x - p_x) - theta - yaw), p = the sensor position at pose s.
"""

from __future__ import annotations

from pathlib import Path
from typing import Literal

import numpy as np
from pydantic import Field, model_validator

from slamcore.models.base import MeasurementModel
from slamcore.models.motion import wrap_angle
from slamcore.schema import PositiveAngleStdDeg, PositiveStd


class RangeBearing(MeasurementModel):
    """Range-bearing sensor: noise, field of view, maximum range, mounting offset (x forward, y left, yaw)."""

    model: Literal["range_bearing"] = Field("range_bearing", description="measurement model")
    sigma_range: PositiveStd = Field(0.1, description="range noise std [m], above 0")
    sigma_bearing_deg: PositiveAngleStdDeg = Field(1.0, description="bearing noise std [deg], above 0 and at most "
                                                   "45 (slamcore.schema.MAX_ANGLE_STD_DEG)")
    max_range: float = Field(12.0, gt=0, description="landmarks beyond this are not expected to be seen [m]")
    min_range: float = Field(0.0, ge=0, description="landmarks nearer than this are not expected [m]")
    fov_deg: float = Field(180.0, gt=0, le=360, description="field of view, centred on the sensor axis [deg]")
    offset: tuple[float, float, float] = Field((0.0, 0.0, 0.0), description="sensor (x, y, yaw[rad]) on the vehicle")

    @model_validator(mode="after")
    def _range_window(self) -> RangeBearing:
        """An empty range window (min_range above max_range) would expect no landmark anywhere: one line."""
        if self.min_range > self.max_range:
            raise ValueError(f"min_range {self.min_range:g} m is beyond max_range {self.max_range:g} m, so no "
                             "landmark would ever be expected in view; set min_range below max_range")
        return self

    @property
    def Q(self) -> np.ndarray:
        return np.diag([self.sigma_range**2, np.deg2rad(self.sigma_bearing_deg) ** 2])

    def bearing_range_mount(self) -> tuple[float, float, float]:
        return self.offset

    def mounting(self) -> tuple[str, tuple[float, float, float], np.ndarray]:
        """The sensor's frame on the vehicle, for the log's /tf: its name, its origin in base_link and its axes
        (turned by the offset's yaw) in base_link's."""
        x, y, yaw = self.offset
        c, s = np.cos(yaw), np.sin(yaw)
        return "sensor", (x, y, 0.0), np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])

    def device_constants(self) -> dict[str, int | float]:
        return {"OX": float(self.offset[0]), "OY": float(self.offset[1]), "YAW": float(self.offset[2]),
                "MAX_RANGE2": float(self.max_range**2), "MIN_RANGE2": float(self.min_range**2),
                "LIMITED_FOV": int(self.fov_deg < 360), "COS_HALF_FOV": float(np.cos(np.deg2rad(self.fov_deg) / 2))}

    def device_source(self) -> str:
        return (Path(__file__).parent / "range_bearing.h").read_text()

    def sensor_position(self, pose: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        ox, oy, _ = self.offset
        c, s = np.cos(pose[..., 2]), np.sin(pose[..., 2])
        return pose[..., 0] + ox * c - oy * s, pose[..., 1] + ox * s + oy * c

    def predict(self, pose: np.ndarray, lm: np.ndarray) -> np.ndarray:
        """z_hat (..., 2) of landmarks lm (..., 2) from poses (..., 3) (broadcast)."""
        px, py = self.sensor_position(pose)
        dx, dy = lm[..., 0] - px, lm[..., 1] - py
        r = np.hypot(dx, dy)
        b = wrap_angle(np.arctan2(dy, dx) - pose[..., 2] - self.offset[2])
        return np.stack([r, b], axis=-1)

    def terms(self, x, y, th, lx, ly):
        """Prediction and Jacobians in components (the form the kernels use): returns
        (z_r, z_b, Hm, Hs) with Hm = (m00, m01, m10, m11) and Hs = (s00, s01, s02, s10, s11, s12), row-major."""
        ox, oy, yaw = self.offset
        c, s = np.cos(th), np.sin(th)
        dpx = -ox * s - oy * c  # d(sensor position)/d theta
        dpy = ox * c - oy * s
        dx = lx - (x + ox * c - oy * s)
        dy = ly - (y + ox * s + oy * c)
        q = np.maximum(dx * dx + dy * dy, 1e-18)
        r = np.sqrt(q)
        m00, m01, m10, m11 = dx / r, dy / r, -dy / q, dx / q
        zb = wrap_angle(np.arctan2(dy, dx) - th - yaw)
        Hs = (-m00, -m01, -(m00 * dpx + m01 * dpy), -m10, -m11, -(m10 * dpx + m11 * dpy) - 1.0)
        return r, zb, (m00, m01, m10, m11), Hs

    def jacobians(self, pose: np.ndarray, lm: np.ndarray, anchor: np.ndarray | None = None
                  ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """z_hat (..., 2), H_s = dh/ds (..., 2, 3), H_m = dh/dm (..., 2, 2); point landmarks have no anchor."""
        zr, zb, Hm, Hs = self.terms(pose[..., 0], pose[..., 1], pose[..., 2], lm[..., 0], lm[..., 1])
        shape = np.shape(zr)
        return (np.stack([zr, zb], -1), np.stack(np.broadcast_arrays(*Hs), -1).reshape(shape + (2, 3)),
                np.stack(np.broadcast_arrays(*Hm), -1).reshape(shape + (2, 2)))

    def inverse(self, pose: np.ndarray, z: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Landmark mean (..., 2) from an observation, and G = d mean / d z (..., 2, 2)."""
        px, py = self.sensor_position(pose)
        phi = pose[..., 2] + self.offset[2] + z[..., 1]
        c, s = np.cos(phi), np.sin(phi)
        r = z[..., 0]
        mean = np.stack([px + r * c, py + r * s], axis=-1)
        G = np.empty(mean.shape[:-1] + (2, 2))
        G[..., 0, 0] = c
        G[..., 0, 1] = -r * s
        G[..., 1, 0] = s
        G[..., 1, 1] = r * c
        return mean, G

    def initialize(self, pose: np.ndarray, z: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """FB4: the landmark mean (..., 2), its covariance G Q G^T (..., 2, 2) and an empty anchor (..., 0)."""
        mean, G = self.inverse(pose, z)
        return mean, G @ self.Q @ np.swapaxes(G, -1, -2), np.empty(mean.shape[:-1] + (0,))

    def points(self, mean: np.ndarray, cov: np.ndarray, anchor: np.ndarray | None = None
               ) -> tuple[np.ndarray, np.ndarray]:
        """Landmarks as Euclidean points (N, 2) with their x-y covariances (N, 2, 2): the state itself."""
        return mean, cov

    def wrap(self, innovation: np.ndarray) -> np.ndarray:
        """Innovations (..., 2) with the bearing wrapped to (-pi, pi]."""
        out = np.array(innovation, dtype=float, copy=True)
        out[..., 1] = wrap_angle(out[..., 1])
        return out

    def sees(self, pose: np.ndarray, lm: np.ndarray, anchor: np.ndarray | None = None) -> np.ndarray:
        """`visible` on arrays: poses (..., 3), landmarks (..., 2) (broadcast)."""
        return self.visible(pose[..., 0], pose[..., 1], pose[..., 2], lm[..., 0], lm[..., 1])

    def in_view(self, z_hat: np.ndarray) -> np.ndarray:
        """Whether a predicted measurement lies inside the sensor's range and field of view."""
        half = np.deg2rad(self.fov_deg) / 2
        return (z_hat[..., 0] <= self.max_range) & (z_hat[..., 0] >= self.min_range) & (np.abs(z_hat[..., 1]) <= half)

    def visible(self, x, y, th, lx, ly) -> np.ndarray:
        """`in_view` of landmarks (lx, ly) from poses (x, y, th), without an arctan: the bearing is inside the
        field of view when the landmark's component along the sensor axis is at least r cos(fov / 2)."""
        ox, oy, yaw = self.offset
        c, s = np.cos(th), np.sin(th)
        dx = lx - (x + ox * c - oy * s)
        dy = ly - (y + ox * s + oy * c)
        q = dx * dx + dy * dy
        ca, sa = np.cos(th + yaw), np.sin(th + yaw)
        ok = (q <= self.max_range**2) & (q >= self.min_range**2)
        if self.fov_deg < 360:
            ok &= dx * ca + dy * sa >= np.cos(np.deg2rad(self.fov_deg) / 2) * np.sqrt(q)
        return ok
