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

from typing import Annotated, ClassVar, Literal

import numpy as np
from pydantic import AfterValidator, ConfigDict, Field

from slamcore.schema import Checked, Std

TWO_PI = 2.0 * np.pi
NOISE_ABS = "std of (u1, u2) per reading (per 1 s reading for rates), absolute; 0 or more (slamcore.schema.Std)"
NOISE_REL = "std of (u1, u2) per reading (per 1 s reading for rates), per unit of |u|; 0 or more"


def _scale(value: float) -> float:
    if value <= 0:
        raise ValueError("a calibration scale is the factor from a reading to the true (u1, u2), above 0 (1: the "
                         "reading as it is): 0 turns every reading into no motion and a negative one reverses it")
    return value


#: a calibration factor from a reading to the true control: above 0
Scale = Annotated[float, AfterValidator(_scale)]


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


class _Motion(Checked):
    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)
    noise_abs: tuple[Std, Std] = Field((0.0, 0.0), description=NOISE_ABS)
    noise_rel: tuple[Std, Std] = Field((0.0, 0.0), description=NOISE_REL)

    rates: ClassVar[bool] = False  # u1, u2 are rates integrated over dt

    def control_std(self, u: np.ndarray) -> np.ndarray:
        """Std of (u1, u2) for readings (..., 3): shape (..., 2)."""
        std = np.asarray(self.noise_abs) + np.asarray(self.noise_rel) * np.abs(u[..., :2])
        if self.rates:
            std = std / np.sqrt(np.maximum(u[..., 2:3], 1e-9))
        return std

    scale: tuple[Scale, Scale] = Field((1.0, 1.0), description="calibration: true (u1, u2) = scale * reading "
                                        "(each above 0)")

    def _calibrated(self, u: np.ndarray) -> np.ndarray:
        if self.scale == (1.0, 1.0):
            return u
        c = np.array(u, dtype=float, copy=True)
        c[..., 0] *= self.scale[0]
        c[..., 1] *= self.scale[1]
        return c

    def displacement(self, u: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(delta_s, delta_theta) of readings (..., 3), after calibration."""
        return self._displacement(self._calibrated(u))

    def displacement_jacobian(self, u: np.ndarray) -> np.ndarray:
        """d(delta_s, delta_theta) / d(u1, u2) of the readings, shape (..., 2, 2)."""
        return self._jacobian(self._calibrated(u)) * np.asarray(self.scale)

    def controls(self, ds: np.ndarray, dth: np.ndarray, dt: np.ndarray) -> np.ndarray:
        """The readings (..., 3) that produce the displacement (the simulator's odometry)."""
        u = self._controls(ds, dth, dt)
        u[..., 0] /= self.scale[0]
        u[..., 1] /= self.scale[1]
        return u

    def _displacement(self, u: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        raise NotImplementedError

    def _jacobian(self, u: np.ndarray) -> np.ndarray:
        raise NotImplementedError

    def _controls(self, ds: np.ndarray, dth: np.ndarray, dt: np.ndarray) -> np.ndarray:
        raise NotImplementedError


class DiffDrive(_Motion):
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


class Unicycle(_Motion):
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


class Ackermann(_Motion):
    """Ackermann (car-like): u = (v [m/s] at the encoder wheel, steering [rad], dt [s]).

    The pose is the rear-axle centre. The encoder sits `encoder_offset` (H) from the centre line, so the
    centre-line speed is v / (1 - tan(steer) H / L) (Victoria Park); delta_theta = v_c dt tan(steer) / L.
    """

    model: Literal["ackermann"] = Field("ackermann", description="motion model")
    rates: ClassVar[bool] = True
    wheelbase: float = Field(2.83, gt=0, description="L [m]")
    encoder_offset: float = Field(0.76, description="H [m], encoder wheel from the centre line")
    noise_abs: tuple[Std, Std] = Field((0.05, 0.01), description=NOISE_ABS)
    noise_rel: tuple[Std, Std] = Field((0.02, 0.0), description=NOISE_REL)

    def _vc(self, u):
        return u[..., 0] / (1.0 - np.tan(u[..., 1]) * self.encoder_offset / self.wheelbase)

    def _displacement(self, u):
        vc = self._vc(u)
        return vc * u[..., 2], vc * u[..., 2] * np.tan(u[..., 1]) / self.wheelbase

    def _jacobian(self, u):
        L, H = self.wheelbase, self.encoder_offset
        v, s, dt = u[..., 0], u[..., 1], u[..., 2]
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
        return np.stack([v, np.arctan(t), np.broadcast_to(dt, ds.shape)], axis=-1)


MotionModel = DiffDrive | Unicycle | Ackermann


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
