"""An example third-party sensor with raw data of its own: radio beacons that a direction-finding receiver on the
robot hears. Three plugin classes, no core file touched:

- `BeaconPings`, the modality (`Step.raw["beacons"]`): a step's pings, an array (N, 4) of rows (beacon id,
  range [m], bearing [rad], signal-to-noise ratio [dB]), logged as one JSON message a step on /beacons/pings
  (its own JSON schema, which Foxglove's Raw Messages and Plot panels show) and read back exactly for replay;
- `BeaconSource` (`source.kind: beacon_sim`): the built-in simulated world, its observations heard as pings;
- `BeaconSensor` (`sensor.kind: beacons`): the pings in, range-bearing observations with the beacons' ids out,
  the pings too weak to trust (`min_snr_db`) left out.

    pip install ./docs/examples/slamcore-example-sensor
    slamcore run configs/sim.yaml -o runs/beacons --set source.kind=beacon_sim --set sensor.kind=beacons
    slamcore replay runs/beacons/run.mcap -o runs/beacons-replay     # the same run, byte for byte
"""

from __future__ import annotations

import json
from collections.abc import Callable, Iterator

import numpy as np
from pydantic import Field, model_validator

from slamcore import hookimpl
from slamcore.record import LogChannels, Modality
from slamcore.sensor import Observations, Prediction, Sensor, SensorOptions
from slamcore.sources import Step
from slamcore.sources.sim import SimOptions, SimSource

KEY = "beacons"
PINGS = "/beacons/pings"


class BeaconPings(Modality):
    """One message a step: {"t": t, "pings": [[id, range, bearing, snr], ...]} (JSON numbers print as the shortest
    text that reads back to the same float64, so decode gives the array back bit for bit)."""

    key = KEY
    topic = PINGS
    channels = {PINGS: "slamcore_example.BeaconPings"}
    schemas = {"slamcore_example.BeaconPings": {
        "title": "slamcore_example.BeaconPings", "type": "object",
        "description": "the radio beacons heard in one step: id, range [m], bearing [rad], signal-to-noise [dB]",
        "properties": {"t": {"type": "number"},
                       "pings": {"type": "array", "items": {"type": "array", "items": {"type": "number"}}}}}}

    def encode(self, log: LogChannels, t: float, data: np.ndarray) -> None:
        log.put(PINGS, t, json.dumps({"t": t, "pings": np.asarray(data, float).tolist()}).encode())

    def decode(self, data: bytes) -> np.ndarray:
        return np.array(json.loads(data)["pings"], float).reshape(-1, 4)

    def gather(self, items: list[np.ndarray]) -> np.ndarray:
        return np.vstack(items)


class BeaconSourceOptions(SimOptions):
    kind: str = Field("beacon_sim", description="this source")
    snr_at_1m_db: float = Field(40.0, description="a beacon's signal-to-noise ratio at 1 m [dB] (falls as 1/r^2)")

    @model_validator(mode="after")
    def _ids(self) -> BeaconSourceOptions:
        if self.hide_ids:
            raise ValueError("hide_ids: a beacon's ping always carries its id; leave hide_ids out")
        return self


class BeaconSource(SimSource):
    """The simulated world of `source.kind: sim`; each landmark a beacon, each observation of it a ping."""

    kind = "beacon_sim"
    Options = BeaconSourceOptions

    def steps(self) -> Iterator[Step]:
        for step in super().steps():
            r = step.z[:, 0]
            snr = self.options.snr_at_1m_db - 20.0 * np.log10(np.maximum(r, 1e-3))
            pings = np.column_stack([step.ids, step.z, snr])
            yield Step(t=step.t, controls=step.controls, z=np.zeros((0, 2)), ids=np.zeros(0, np.int64),
                       truth=step.truth, raw={KEY: pings})


class BeaconSensorOptions(SensorOptions):
    kind: str = Field("beacons", description="this sensor")
    min_snr_db: float = Field(20.0, description="pings weaker than this are left out [dB]")


class BeaconSensor(Sensor):
    """Each ping strong enough is an observation (range, bearing) of the beacon whose id it carries."""

    kind = "beacons"
    modality = KEY
    gives_ids = True
    Options = BeaconSensorOptions

    def observe(self, step: Step, predicted: Callable[[], Prediction]) -> Observations:
        pings = step.raw.get(KEY, np.zeros((0, 4)))
        kept = pings[pings[:, 3] >= self.options.min_snr_db]
        return Observations(kept[:, 1:3].copy(), kept[:, 0].astype(np.int64))


@hookimpl
def register_modalities(register):
    register(BeaconPings)


@hookimpl
def register_sources(register):
    register(BeaconSource)


@hookimpl
def register_sensors(register):
    register(BeaconSensor)
