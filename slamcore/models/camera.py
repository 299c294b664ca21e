"""Monocular camera with inverse-depth landmarks (the paper's sections 2.4 and 2.6; Civera, Davison, Montiel 2008).

Frames: the world and the robot are x forward, y left, z up; the camera is x right, y down, z along the optical
axis. The camera sits at `height` above the floor, `x` ahead of and `y` left of the robot's origin, turned by `yaw`
and tilted down by `pitch`: R_wc = Rz(theta + yaw) Ry(pitch) B, with B the fixed turn from camera to robot axes.

A landmark of a particle is a ray from its anchor `a` (that particle's camera position at the first view, a constant
of the landmark) with EKF state mu = (azimuth theta_i, elevation phi_i, inverse depth rho). With
m = (cos phi cos theta, cos phi sin theta, sin phi) and c the camera position at pose s,

    h_c = R_cw (rho (a - c) + m)                      (the point's direction in the camera, times rho)
    h(s, mu) = (c_u + f k_u h_x / h_z, c_v + f k_v h_y / h_z)          (paper eq. 3)

h_c is rho times the point in camera coordinates, so the projection is the point's, and it stays finite as
rho -> 0 (points at infinity). Everything here works on arrays of any leading shape (..., 3) and returns matrices
(..., 2, 3): the form the generic reference path (slamcore/reference/generic.py) and the GPU kernels use.
"""

from __future__ import annotations

from pathlib import Path
from typing import ClassVar, Literal

import numpy as np
from pydantic import Field

from slamcore.models.base import ConformanceCase, MeasurementModel
from slamcore.schema import PositiveStd

# camera axes in robot axes: camera z (optical axis) = robot x, camera x (right) = -robot y, camera y (down) = -z
B = np.array([[0.0, 0.0, 1.0], [-1.0, 0.0, 0.0], [0.0, -1.0, 0.0]])


def _rot_z(a: np.ndarray) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    R = np.zeros(np.shape(a) + (3, 3))
    R[..., 0, 0], R[..., 0, 1], R[..., 1, 0], R[..., 1, 1], R[..., 2, 2] = c, -s, s, c, 1.0
    return R


def _rot_y(a: float) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def ray(theta: np.ndarray, phi: np.ndarray) -> np.ndarray:
    """m(theta, phi) (..., 3): the unit direction of azimuth theta and elevation phi."""
    cp = np.cos(phi)
    return np.stack([cp * np.cos(theta), cp * np.sin(theta), np.sin(phi)], axis=-1)


class Camera(MeasurementModel):
    """Pinhole camera on the robot, observing inverse-depth point landmarks in pixels."""

    model: Literal["camera"] = Field("camera", description="measurement model")
    width: int = Field(640, gt=0, le=16384, description="image width [px]")
    height_px: int = Field(480, gt=0, le=16384, description="image height [px]")
    cu: float = Field(320.0, description="principal point c_u [px]")
    cv: float = Field(240.0, description="principal point c_v [px]")
    fku: float = Field(500.0, gt=0, description="focal length f k_u [px]")
    fkv: float = Field(500.0, gt=0, description="focal length f k_v [px]")
    sigma_px: PositiveStd = Field(1.0, description="pixel noise std [px], above 0")
    height: float = Field(0.3, description="camera height above the floor [m]")
    x: float = Field(0.0, description="camera ahead of the robot's origin [m]")
    y: float = Field(0.0, description="camera left of the robot's origin [m]")
    yaw_deg: float = Field(0.0, description="camera yaw from the robot's heading [deg]")
    pitch_deg: float = Field(0.0, description="camera tilt down [deg]")
    rho0: float = Field(0.25, gt=0, description="initial inverse depth [1/m] (the paper: 0.25)")
    sigma_rho: PositiveStd = Field(0.25, description="initial inverse-depth std [1/m], above 0")
    min_depth: float = Field(0.1, gt=0, description="points nearer than this along the axis are not expected [m]")

    #: what a dataset's calibration and frames give (a source may fill them in: Source.resolve_config)
    CALIBRATION: ClassVar[tuple[str, ...]] = ("fku", "fkv", "cu", "cv", "width", "height_px")
    dim: ClassVar[int] = 3
    anchor_dim: ClassVar[int] = 3

    @property
    def Q(self) -> np.ndarray:
        return np.eye(2) * self.sigma_px**2

    def device_constants(self) -> dict[str, int | float]:
        mount = self.mount()
        return {"CU": float(self.cu), "CV": float(self.cv), "FKU": float(self.fku), "FKV": float(self.fkv),
                "WIDTH_PX": float(self.width), "HEIGHT_PX": float(self.height_px),
                "CAM_X": float(self.x), "CAM_Y": float(self.y), "CAM_H": float(self.height),
                "CAM_YAW": float(np.deg2rad(self.yaw_deg)),
                **{f"MNT{i}{j}": float(mount[i, j]) for i in range(3) for j in range(3)},  # Ry(pitch) B
                "RHO0": float(self.rho0), "SIGMA_RHO2": float(self.sigma_rho**2), "MIN_DEPTH": float(self.min_depth)}

    def device_source(self) -> str:
        return (Path(__file__).parent / "camera.h").read_text()

    @classmethod
    def conformance_cases(cls) -> list[ConformanceCase]:
        """Mapped, new, by maximum likelihood, gated and per-observation inverse-depth landmarks, and the camera on
        a unicycle, for a camera mounted off the robot's origin, turned and tilted."""
        from slamcore.models.motion import Unicycle

        cam = cls(x=0.2, y=-0.05, height=0.4, yaw_deg=3.0, pitch_deg=5.0)
        unicycle = Unicycle.conformance_cases()[0]
        return [ConformanceCase("camera", measurement=cam),
                ConformanceCase("camera_unicycle", unicycle.motion, unicycle.controls, cam, unicycle.ids),
                ConformanceCase("camera_all_new", measurement=cam, ids=(8, 9, 10, 11, 12), fill=0.25),
                ConformanceCase("camera_max_likelihood", measurement=cam, ids=(0, 2, 5, 11, 13),
                                settings={"association": "ml", "p_new": 1e-12}),
                ConformanceCase("camera_gated", measurement=cam, ids=(0, 2, 4, 6),
                                settings={"gate_chi2": 3.0, "outliers": [1, 3]}),
                ConformanceCase("camera_per_observation", measurement=cam, settings={"weights": "per_observation"})]

    def mount(self) -> np.ndarray:
        """Ry(pitch) B: camera axes in robot axes."""
        return _rot_y(np.deg2rad(self.pitch_deg)) @ B

    def mounting(self) -> tuple[str, tuple[float, float, float], np.ndarray]:
        """The camera's frame on the vehicle, for the log's /tf: its name, its origin in base_link and its axes
        (optical: z ahead, y down) in base_link's."""
        return "camera", (self.x, self.y, self.height), _rot_z(np.deg2rad(self.yaw_deg)) @ self.mount()

    def rotation_cw(self, th: np.ndarray) -> np.ndarray:
        """R_cw (..., 3, 3) at headings th: world vectors into camera coordinates."""
        R_wc = _rot_z(np.asarray(th) + np.deg2rad(self.yaw_deg)) @ self.mount()
        return np.swapaxes(R_wc, -1, -2)

    def position(self, pose: np.ndarray) -> np.ndarray:
        """The camera's position c (..., 3) at poses (..., 3)."""
        c, s = np.cos(pose[..., 2]), np.sin(pose[..., 2])
        return np.stack([pose[..., 0] + self.x * c - self.y * s, pose[..., 1] + self.x * s + self.y * c,
                         np.full(np.shape(c), self.height)], axis=-1)

    def direction(self, pose: np.ndarray, lm: np.ndarray, anchor: np.ndarray) -> np.ndarray:
        """h_c (..., 3) = R_cw (rho (a - c) + m)."""
        d = lm[..., 2:3] * (anchor - self.position(pose)) + ray(lm[..., 0], lm[..., 1])
        return np.einsum("...ij,...j->...i", self.rotation_cw(pose[..., 2]), d)

    def project(self, hc: np.ndarray) -> np.ndarray:
        """Pixels (..., 2) of camera-frame directions (..., 3) (eq. 3)."""
        return np.stack([self.cu + self.fku * hc[..., 0] / hc[..., 2], self.cv + self.fkv * hc[..., 1] / hc[..., 2]],
                        axis=-1)

    def predict(self, pose: np.ndarray, lm: np.ndarray, anchor: np.ndarray) -> np.ndarray:
        """z_hat (..., 2) of landmarks (..., 3) with anchors (..., 3) from poses (..., 3) (broadcast)."""
        return self.project(self.direction(pose, lm, anchor))

    def jacobians(self, pose: np.ndarray, lm: np.ndarray, anchor: np.ndarray
                  ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """z_hat (..., 2), H_s = dh/ds (..., 2, 3) and H_m = dh/dmu (..., 2, 3)."""
        pose, lm, anchor = np.broadcast_arrays(pose, lm, anchor)
        th, rho = pose[..., 2], lm[..., 2]
        R = self.rotation_cw(th)
        cam = self.position(pose)
        d = rho[..., None] * (anchor - cam) + ray(lm[..., 0], lm[..., 1])
        hc = np.einsum("...ij,...j->...i", R, d)
        z = self.project(hc)
        iz = 1.0 / hc[..., 2]
        P = np.zeros(hc.shape[:-1] + (2, 3))  # d pixel / d h_c
        P[..., 0, 0] = self.fku * iz
        P[..., 0, 2] = -self.fku * hc[..., 0] * iz * iz
        P[..., 1, 1] = self.fkv * iz
        P[..., 1, 2] = -self.fkv * hc[..., 1] * iz * iz
        # d h_c / d s: x and y move the camera; theta moves it and turns R_cw (d R_cw / d th = -R_cw [e_z]x)
        c, s = np.cos(th), np.sin(th)
        dcam_dth = np.stack([-self.x * s - self.y * c, self.x * c - self.y * s, np.zeros_like(th)], axis=-1)
        ez_cross_d = np.stack([-d[..., 1], d[..., 0], np.zeros_like(th)], axis=-1)
        Ds = np.empty(hc.shape + (3,))
        Ds[..., 0] = -rho[..., None] * R[..., :, 0]
        Ds[..., 1] = -rho[..., None] * R[..., :, 1]
        Ds[..., 2] = np.einsum("...ij,...j->...i", R, -ez_cross_d - rho[..., None] * dcam_dth)
        # d h_c / d mu: the ray turns with (theta_i, phi_i); rho scales (a - c)
        ct, st = np.cos(lm[..., 0]), np.sin(lm[..., 0])
        cp, sp = np.cos(lm[..., 1]), np.sin(lm[..., 1])
        dm_dt = np.stack([-cp * st, cp * ct, np.zeros_like(ct)], axis=-1)
        dm_dp = np.stack([-sp * ct, -sp * st, cp], axis=-1)
        Dm = np.empty(hc.shape + (3,))
        Dm[..., 0] = np.einsum("...ij,...j->...i", R, dm_dt)
        Dm[..., 1] = np.einsum("...ij,...j->...i", R, dm_dp)
        Dm[..., 2] = np.einsum("...ij,...j->...i", R, anchor - cam)
        return z, P @ Ds, P @ Dm

    def initialize(self, pose: np.ndarray, z: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """FB4: from pixels z (..., 2) seen at poses (..., 3), the landmark mean (theta_i, phi_i, rho0), its
        covariance (..., 3, 3) (the pixel noise through the back-projection, and sigma_rho on rho) and the anchor."""
        pose = np.broadcast_to(pose, np.broadcast_shapes(pose.shape[:-1], z.shape[:-1]) + (3,))
        r_c = np.stack([(z[..., 0] - self.cu) / self.fku, (z[..., 1] - self.cv) / self.fkv,
                        np.ones(z.shape[:-1])], axis=-1)
        R_wc = np.swapaxes(self.rotation_cw(pose[..., 2]), -1, -2)
        r = np.einsum("...ij,...j->...i", R_wc, r_c)
        q = r[..., 0] ** 2 + r[..., 1] ** 2
        theta = np.arctan2(r[..., 1], r[..., 0])
        phi = np.arctan2(r[..., 2], np.sqrt(q))
        mean = np.stack([theta, phi, np.full(theta.shape, self.rho0)], axis=-1)
        # d(theta, phi)/d r (world ray), d r / d z = R_wc[:, :2] diag(1/fku, 1/fkv)
        n2 = q + r[..., 2] ** 2
        sq = np.sqrt(q)
        G = np.zeros(theta.shape + (2, 3))
        G[..., 0, 0], G[..., 0, 1] = -r[..., 1] / q, r[..., 0] / q
        G[..., 1, 0] = -r[..., 0] * r[..., 2] / (sq * n2)
        G[..., 1, 1] = -r[..., 1] * r[..., 2] / (sq * n2)
        G[..., 1, 2] = sq / n2
        Jz = G @ (R_wc[..., :, :2] * np.array([1.0 / self.fku, 1.0 / self.fkv]))
        cov = np.zeros(theta.shape + (3, 3))
        cov[..., :2, :2] = self.sigma_px**2 * Jz @ np.swapaxes(Jz, -1, -2)
        cov[..., 2, 2] = self.sigma_rho**2
        return mean, cov, self.position(pose)

    def in_view(self, hc: np.ndarray, z_hat: np.ndarray) -> np.ndarray:
        """In front of the camera (depth above min_depth, rho-scaled) and inside the image."""
        return ((hc[..., 2] > 0) & (z_hat[..., 0] >= 0) & (z_hat[..., 0] < self.width) & (z_hat[..., 1] >= 0)
                & (z_hat[..., 1] < self.height_px))

    def sees(self, pose: np.ndarray, lm: np.ndarray, anchor: np.ndarray) -> np.ndarray:
        """Whether each landmark projects into the image from each pose (broadcast)."""
        hc = self.direction(pose, lm, anchor)
        with np.errstate(divide="ignore", invalid="ignore"):
            return self.in_view(hc, self.project(hc)) & (hc[..., 2] > self.min_depth * lm[..., 2])

    def project_points(self, pose: np.ndarray, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Pixels (..., 2) of Euclidean points (..., 3) from poses (..., 3), and whether each is in view."""
        hc = np.einsum("...ij,...j->...i", self.rotation_cw(pose[..., 2]), points - self.position(pose))
        with np.errstate(divide="ignore", invalid="ignore"):
            z = self.project(hc)
            return z, self.in_view(hc, z) & (hc[..., 2] > self.min_depth)

    def point(self, lm: np.ndarray, anchor: np.ndarray) -> np.ndarray:
        """The Euclidean point (..., 3) of a landmark: a + m / rho."""
        return anchor + ray(lm[..., 0], lm[..., 1]) / lm[..., 2:3]

    def points(self, mean: np.ndarray, cov: np.ndarray, anchor: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Landmarks as Euclidean points (N, 3) and the x-y block of their covariance (N, 2, 2), through the
        Jacobian of a + m / rho (first order: wide where the depth is still uncertain)."""
        theta, phi, rho = mean[..., 0], mean[..., 1], mean[..., 2]
        ct, st, cp, sp = np.cos(theta), np.sin(theta), np.cos(phi), np.sin(phi)
        m = ray(theta, phi)
        J = np.zeros(mean.shape[:-1] + (2, 3))
        J[..., 0, 0], J[..., 1, 0] = -cp * st / rho, cp * ct / rho
        J[..., 0, 1], J[..., 1, 1] = -sp * ct / rho, -sp * st / rho
        J[..., 0, 2], J[..., 1, 2] = -m[..., 0] / rho**2, -m[..., 1] / rho**2
        return self.point(mean, anchor), J @ cov @ np.swapaxes(J, -1, -2)

    def wrap(self, innovation: np.ndarray) -> np.ndarray:
        """Pixel innovations need no wrapping (the range-bearing model wraps its bearing)."""
        return innovation


__all__ = ["Camera", "ray"]
