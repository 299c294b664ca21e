"""An example slamcore backend: FB5 on its own ("device") copies of the particle set."""

from __future__ import annotations

import numpy as np

from slamcore import PERSISTENT, Availability, Backend, StepInputs, hookimpl, rng


class ExampleBackend(Backend):
    name = "example"
    blocks = frozenset({"FB5"})
    description = "example plugin: FB5 resampling on device-style copies"

    @classmethod
    def availability(cls) -> Availability:
        return Availability(True, "pure numpy")

    def bind(self, spec, state) -> None:
        super().bind(spec, state)
        self.device: dict[str, np.ndarray] = {}

    def upload(self, name: str, array: np.ndarray) -> None:
        self.device[name] = np.array(array, copy=True)

    def download(self, name: str) -> np.ndarray:
        return self.device[name]

    def compute(self, block: str, inputs: StepInputs) -> dict:
        lw = self.device["log_weight"]
        lw = lw - np.logaddexp.reduce(lw)
        w = np.exp(lw)
        M = w.size
        neff = float(1.0 / np.dot(w, w))
        if neff >= self.spec.resampling_threshold * M:
            self.device["log_weight"] = lw
            self.device["ancestor"] = np.arange(M, dtype=np.int32)
            return {"neff": neff, "resampled": False}
        scheme = self.spec.resampling
        counters = np.zeros(1, np.uint32) if scheme == "systematic" else np.arange(M, dtype=np.uint32)
        u = rng.uniforms(self.spec.seed, inputs.step, "FB5", counters)[:, 0]
        picks = self._ancestors(scheme, w, u)
        for name in PERSISTENT:
            self.device[name] = self.device[name][picks]
        self.device["log_weight"] = np.full(M, -np.log(M))
        self.device["ancestor"] = picks.astype(np.int32)
        return {"neff": neff, "resampled": True}

    @staticmethod
    def _ancestors(scheme: str, w: np.ndarray, u: np.ndarray) -> np.ndarray:
        M = w.size

        def draw(weights: np.ndarray, positions: np.ndarray) -> np.ndarray:
            cdf = np.cumsum(weights)
            cdf[-1] = 1.0
            return np.minimum(np.searchsorted(cdf, positions, side="right"), M - 1)

        if scheme == "residual":
            whole = np.floor(M * w).astype(np.int64)
            left = M - int(whole.sum())
            kept = np.repeat(np.arange(M), whole)
            if not left:
                return kept
            rest = M * w - whole
            return np.concatenate([kept, draw(rest / rest.sum(), u[:left])])
        positions = {"systematic": (np.arange(M) + u[0]) / M, "stratified": (np.arange(M) + u) / M,
                     "multinomial": u}[scheme]
        return draw(w, positions)


@hookimpl
def register_backends(register):
    register(ExampleBackend)
