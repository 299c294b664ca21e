"""Motion models. Every model maps one control reading to a displacement (delta_s, delta_theta),
which moves the pose by the paper's eq. 2:

    s' = s + (delta_s cos(theta + delta_theta/2), delta_s sin(theta + delta_theta/2), delta_theta)

A control reading is a row (u1, u2, dt); u1 and u2 carry the noise, with standard deviation
`noise_abs + noise_rel * |u|` per component (for differential drive: the paper's wheel slip, eq. 4-5). Where the
controls are rates (unicycle, Ackermann) that standard deviation is the one of a 1 s reading, and a reading of dt
seconds gets it divided by sqrt(dt): the displacement then has variance proportional to dt however the odometry is
split into readings (white noise on the rates).
"""

from __future__ import annotations

from typing import ClassVar, Literal

import numpy as np
from pydantic import Field

from slamcore.models.base import NOISE_ABS, NOISE_REL, ConformanceCase, MotionModel
from slamcore.schema import Std

TWO_PI = 2.0 * np.pi


def wrap_angle(a: np.ndarray) -> np.ndarray:
    """Wrap to (-pi, pi]: a + 2 pi floor((pi - a) / 2 pi)."""
    return a + TWO_PI * np.floor((np.pi - a) * (1.0 / TWO_PI))


def compose(pose: np.ndarray, ds: np.ndarray, dth: np.ndarray) -> np.ndarray:
    """Eq. 2 applied to poses (..., 3)."""
    a = pose[..., 2] + 0.5 * dth
    out = np.empty(np.broadcast_shapes(pose.shape, np.shape(ds) + (3,)))
    out[..., 0] = pose[..., 0] + ds * np.cos(a)
    out[..., 1] = pose[..., 1] + ds * np.sin(a)
    out[..., 2] = wrap_angle(pose[..., 2] + dth)
    return out


def integrate(pose: np.ndarray, ds: np.ndarray, dth: np.ndarray) -> np.ndarray:
    """Eq. 2 applied for each displacement in turn, in one pass (prefix sums): the pose after all of them."""
    if np.size(ds) == 0:
        return np.array(pose, float)
    a = pose[2] + np.cumsum(dth) - 0.5 * dth
    return np.array([pose[0] + np.sum(ds * np.cos(a)), pose[1] + np.sum(ds * np.sin(a)),
                     wrap_angle(pose[2] + np.sum(dth))])


class DiffDrive(MotionModel):
    """Differential drive from wheel encoders (paper eq. 2): u = (n_l, n_r, dt), wheel displacements in m."""

    model: Literal["diff_drive"] = Field("diff_drive", description="motion model")
    track_width: float = Field(0.5, gt=0, description="distance between the wheels b [m]")
    noise_abs: tuple[Std, Std] = Field((0.0005, 0.0005), description=NOISE_ABS)
    noise_rel: tuple[Std, Std] = Field((0.05, 0.05), description=NOISE_REL)

    def _displacement(self, u):
        return 0.5 * (u[..., 0] + u[..., 1]), (u[..., 1] - u[..., 0]) / self.track_width

    def _jacobian(self, u):
        b = self.track_width
        J = np.empty(u.shape[:-1] + (2, 2))
        J[..., 0, :] = 0.5
        J[..., 1, 0] = -1.0 / b
        J[..., 1, 1] = 1.0 / b
        return J

    def _controls(self, ds, dth, dt):
        half = 0.5 * dth * self.track_width
        return np.stack([ds - half, ds + half, np.broadcast_to(dt, np.shape(ds))], axis=-1)

    def device_constants(self) -> dict[str, int | float]:
        return {"TRACK_WIDTH": float(self.track_width)}

    def device_source(self) -> str:
        return "    d.ds = 0.5f * (u0 + u1); d.dth = (u1 - u0) / TRACK_WIDTH;\n"

    @classmethod
    def conformance_cases(cls) -> list[ConformanceCase]:
        return [ConformanceCase("random", cls(), ((0.10, 0.12, 0.05), (0.11, 0.10, 0.05), (0.09, 0.13, 0.05)))]


class Unicycle(MotionModel):
    """Unicycle: u = (v [m/s], w [rad/s], dt [s]); delta_s = v dt, delta_theta = w dt."""

    model: Literal["unicycle"] = Field("unicycle", description="motion model")
    rates: ClassVar[bool] = True
    noise_abs: tuple[Std, Std] = Field((0.02, 0.02), description=NOISE_ABS)
    noise_rel: tuple[Std, Std] = Field((0.05, 0.05), description=NOISE_REL)

    def _displacement(self, u):
        return u[..., 0] * u[..., 2], u[..., 1] * u[..., 2]

    def _jacobian(self, u):
        J = np.zeros(u.shape[:-1] + (2, 2))
        J[..., 0, 0] = u[..., 2]
        J[..., 1, 1] = u[..., 2]
        return J

    def _controls(self, ds, dth, dt):
        return np.stack([ds / dt, dth / dt, np.broadcast_to(dt, np.shape(ds))], axis=-1)

    def device_source(self) -> str:
        return "    d.ds = u0 * dt; d.dth = u1 * dt;\n"

    @classmethod
    def conformance_cases(cls) -> list[ConformanceCase]:
        return [ConformanceCase("unicycle", cls(), ((1.0, 0.3, 0.05), (1.1, -0.2, 0.05), (0.9, 0.1, 0.05)),
                                ids=(1, 3, 8, 12))]


class Ackermann(MotionModel):
    """Ackermann (car-like): u = (v [m/s] at the encoder wheel, steering [rad], dt [s]).

    The pose is the rear-axle centre. The encoder sits `encoder_offset` (H) from the centre line, so the
    centre-line speed is v / (1 - tan(steer) H / L) (Victoria Park); delta_theta = v_c dt tan(steer) / L. The
    steering angle is the calibrated reading plus `steering_offset` (steer = scale[1] * reading + offset: a
    steering sensor that reads non-zero driving straight; benchmarks/fit_victoria_park.py fits it).
    """

    model: Literal["ackermann"] = Field("ackermann", description="motion model")
    rates: ClassVar[bool] = True
    wheelbase: float = Field(2.83, gt=0, description="L [m]")
    encoder_offset: float = Field(0.76, description="H [m], encoder wheel from the centre line")
    steering_offset: float = Field(0.0, description="added to the (calibrated) steering reading: the angle it "
                                   "reads when the wheels are straight, negated [rad]")
    noise_abs: tuple[Std, Std] = Field((0.05, 0.01), description=NOISE_ABS)
    noise_rel: tuple[Std, Std] = Field((0.02, 0.0), description=NOISE_REL)

    def _steer(self, u):
        return u[..., 1] + self.steering_offset if self.steering_offset else u[..., 1]

    def _displacement(self, u):
        t = np.tan(self._steer(u))
        vc = u[..., 0] / (1.0 - t * self.encoder_offset / self.wheelbase)
        return vc * u[..., 2], vc * u[..., 2] * t / self.wheelbase

    def _jacobian(self, u):
        L, H = self.wheelbase, self.encoder_offset
        v, s, dt = u[..., 0], self._steer(u), u[..., 2]
        t = np.tan(s)
        sec2 = 1.0 + t * t
        den = 1.0 - t * H / L
        vc = v / den
        dvc_dv = 1.0 / den
        dvc_ds = v * (H / L) * sec2 / den**2
        J = np.empty(u.shape[:-1] + (2, 2))
        J[..., 0, 0] = dvc_dv * dt
        J[..., 0, 1] = dvc_ds * dt
        J[..., 1, 0] = dvc_dv * dt * t / L
        J[..., 1, 1] = dt / L * (dvc_ds * t + vc * sec2)
        return J

    def _controls(self, ds, dth, dt):
        L, H = self.wheelbase, self.encoder_offset
        ds = np.asarray(ds, float)
        t = np.divide(dth * L, ds, out=np.zeros_like(ds), where=np.abs(ds) > 1e-12)
        v = ds / dt * (1.0 - t * H / L)
        return np.stack([v, np.arctan(t) - self.steering_offset, np.broadcast_to(dt, ds.shape)], axis=-1)

    def device_constants(self) -> dict[str, int | float]:
        return {"WHEELBASE": float(self.wheelbase), "ENC_OFFSET": float(self.encoder_offset),
                "STEER_OFFSET": float(self.steering_offset)}

    def device_source(self) -> str:
        return ("    float t = tan(u1 + STEER_OFFSET);\n"
                "    float vc = u0 / (1.0f - t * ENC_OFFSET / WHEELBASE);\n"
                "    d.ds = vc * dt; d.dth = vc * dt * t / WHEELBASE;\n")

    @classmethod
    def conformance_cases(cls) -> list[ConformanceCase]:
        readings = ((3.0, 0.1, 0.05), (3.2, 0.05, 0.05), (2.9, -0.1, 0.05))
        return [ConformanceCase("ackermann", cls(), readings, ids=(0, 1, 6, 10)),
                ConformanceCase("ackermann_calibrated", cls(scale=(1.05, 0.9), steering_offset=0.03), readings,
                                ids=(0, 1, 6, 10))]



def pose_jacobians(pose: np.ndarray, ds: np.ndarray, dth: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Jacobians of eq. 2: G = dg/ds (..., 3, 3) and W = dg/d(delta_s, delta_theta) (..., 3, 2)."""
    a = pose[..., 2] + 0.5 * dth
    c, s = np.cos(a), np.sin(a)
    shape = np.broadcast_shapes(pose.shape[:-1], np.shape(ds))
    G = np.zeros(shape + (3, 3))
    G[..., 0, 0] = G[..., 1, 1] = G[..., 2, 2] = 1.0
    G[..., 0, 2] = -ds * s
    G[..., 1, 2] = ds * c
    W = np.zeros(shape + (3, 2))
    W[..., 0, 0] = c
    W[..., 1, 0] = s
    W[..., 0, 1] = -0.5 * ds * s
    W[..., 1, 1] = 0.5 * ds * c
    W[..., 2, 1] = 1.0
    return G, W
