"""A third-party motion model: a kinematic bicycle with wheel slip and understeer (`motion.model: bicycle_slip`).

A reading is u = (v [m/s] at the driven wheel, steering angle delta [rad], dt [s]). The wheel slips by the ratio
`slip`, so the ground speed is v_g = (1 - slip) v; the car turns less than its steering says as it goes faster
(understeer gradient K [s^2/m^2]):

    delta_s = v_g dt,    delta_theta = v_g dt tan(delta) / (L (1 + K v_g^2))

The model carries all slamcore needs of it: that float64 math for the reference backend (and its Jacobian and
inverse), its constants and its branch of the device source for OpenCL and both OpenGL modes, and its conformance
cases. Install it (`pip install docs/examples/slamcore-example-motion`) and run it on the simulator:

    seed: 1
    source: {kind: sim, steps: 300}
    motion:
      model: bicycle_slip
      wheelbase: 2.5
      slip: 0.05
      understeer: 0.01
      noise_abs: [0.05, 0.005]
      noise_rel: [0.02, 0.0]
    measurement: {model: range_bearing, max_range: 12.0}
    backends: {default: opencl}    # or numpy, opengl

`slamcore conformance opencl` (or numpy, or `opengl --mode compute`) then checks it with the built-in models.
"""

from __future__ import annotations

from typing import ClassVar, Literal

import numpy as np
from pydantic import Field

from slamcore import hookimpl
from slamcore.models import ConformanceCase, MotionModel
from slamcore.schema import Std


class BicycleSlip(MotionModel):
    """Kinematic bicycle with wheel slip and understeer: u = (v [m/s], steering [rad], dt [s])."""

    model: Literal["bicycle_slip"] = Field("bicycle_slip", description="motion model")
    rates: ClassVar[bool] = True
    wheelbase: float = Field(2.5, gt=0, description="L [m]")
    slip: float = Field(0.0, ge=0, lt=1, description="wheel slip ratio: ground speed = (1 - slip) v")
    understeer: float = Field(0.0, ge=0, description="understeer gradient K [s^2/m^2]")
    noise_abs: tuple[Std, Std] = Field((0.05, 0.005), description="std of (v, steering) of a 1 s reading")
    noise_rel: tuple[Std, Std] = Field((0.02, 0.0), description="std of (v, steering) per unit of |u|")

    def _displacement(self, u):
        vg = (1.0 - self.slip) * u[..., 0]
        return vg * u[..., 2], vg * u[..., 2] * np.tan(u[..., 1]) / (self.wheelbase * (1.0 + self.understeer * vg**2))

    def _jacobian(self, u):
        a, L, K = 1.0 - self.slip, self.wheelbase, self.understeer
        v, t, dt = u[..., 0], np.tan(u[..., 1]), u[..., 2]
        g = 1.0 + K * (a * v) ** 2
        J = np.zeros(u.shape[:-1] + (2, 2))
        J[..., 0, 0] = a * dt
        J[..., 1, 0] = a * dt * t * (2.0 - g) / (L * g * g)  # d/dv of v / (1 + K a^2 v^2) = (1 - K a^2 v^2) / g^2
        J[..., 1, 1] = a * v * dt * (1.0 + t * t) / (L * g)
        return J

    def _controls(self, ds, dth, dt):
        ds = np.asarray(ds, float)
        vg = ds / dt
        t = np.divide(dth * self.wheelbase * (1.0 + self.understeer * vg**2), ds, out=np.zeros_like(ds),
                      where=np.abs(ds) > 1e-12)
        return np.stack([vg / (1.0 - self.slip), np.arctan(t), np.broadcast_to(dt, ds.shape)], axis=-1)

    def device_constants(self) -> dict[str, int | float]:
        return {"BS_WHEELBASE": float(self.wheelbase), "BS_GROUND": float(1.0 - self.slip),
                "BS_UNDERSTEER": float(self.understeer)}

    def device_source(self) -> str:
        # the body of the devices' displacement(u0, u1, dt): set d.ds and d.dth from the calibrated reading
        return """
    float vg = BS_GROUND * u0;
    d.ds = vg * dt;
    d.dth = vg * dt * tan(u1) / (BS_WHEELBASE * (1.0f + BS_UNDERSTEER * vg * vg));
"""

    @classmethod
    def conformance_cases(cls) -> list[ConformanceCase]:
        readings = ((3.0, 0.12, 0.05), (3.3, -0.05, 0.05), (2.7, 0.2, 0.05))
        hard = cls(slip=0.15, understeer=0.02, scale=(1.02, 0.97), noise_abs=(0.1, 0.01), noise_rel=(0.05, 0.02))
        return [ConformanceCase("bicycle_slip", cls(slip=0.05, understeer=0.01), readings),
                ConformanceCase("bicycle_slip_hard", hard, readings, ids=(1, 3, 8, 12),
                                settings={"association": "ml"})]


@hookimpl
def register_models(register):
    register(BicycleSlip)
