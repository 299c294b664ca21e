"""Issue 27, rules 2 and 3: every plugin call is contained, and the health check stops a finite but absurd estimate.

The third-party plugins here come as a user's would: a distribution (a dist-info with `slamcore` entry points) on
the path, found by `slamcore.plugins.load_plugins`. Each hook (backend block, download, source steps, sensor
observe, sink on_start/on_step/on_finish, import) is made to raise, to exit, to print or to return what the filter
cannot use, and each time the run must end with one line naming the plugin and the hook, exit 1, summary.json
holding the error and a run.mcap that reads whole.
"""

from __future__ import annotations

import contextlib
import io
import json
import math
import os
import signal
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from conftest import ROOT, run_cli

SIM = str(ROOT / "configs" / "sim.yaml")
DIST = "slamcore-boundary-test"

PLUGIN = '''
import os
import sys

import numpy as np

from slamcore import hookimpl
from slamcore.backend import BackendOptions
from slamcore.reference.backend import NumpyBackend
from slamcore.sensor import Observations, Sensor, SensorOptions
from slamcore.sinks import Sink
from slamcore.sources import Step
from slamcore.sources.sim import SimOptions, SimSource


class Odd(BaseException):
    """Neither an Exception nor an exit."""


def act(mode, where):
    if mode == "raise":
        raise ValueError(f"boom in {where}")
    if mode == "exit0":
        sys.exit(0)
    if mode == "exit3":
        sys.exit(3)
    if mode == "odd":
        raise Odd("odd one")
    if mode == "print":
        print("PLUGIN NOISE ON STDOUT")
    if mode == "osexit":
        os._exit(0)


class BadOptions(BackendOptions):
    mode: str = "none"
    block: str = "FB3"
    at: int = 0


class BadBackend(NumpyBackend):
    """The reference, host-resident, with a fault in one block from step `at`."""

    name = "bad"
    Options = BadOptions

    def compute(self, block, inputs):
        o = self.options
        if block == o.block and inputs.step >= o.at:
            if o.mode == "int_pose":  # writes the pose back as int64 (the host arrays are its own)
                out = super().compute(block, inputs)
                self.state.arrays["pose"] = self.state.arrays["pose"].astype(np.int64)
                return out
            if o.mode == "teleport":  # every particle 100 m east: finite, and absurd after 0.1 m of odometry
                out = super().compute(block, inputs)
                self.state.arrays["pose"][:, 0] += 100.0
                return out
            if o.mode == "nan_weight":
                out = super().compute(block, inputs)
                self.state.arrays["log_weight"][0] = np.nan
                return out
            act(o.mode, block)
        return super().compute(block, inputs)


class BadDevice(NumpyBackend):
    """A backend that is not host-resident (its fields move through upload/download), whose download of the pose
    sends int64 from step `at`."""

    name = "bad_dev"
    host_resident = False
    Options = BadOptions

    def begin_step(self, inputs):
        self.k = inputs.step

    def download(self, name):
        a = super().download(name)
        if name == "pose" and self.options.mode == "int_pose" and self.k >= self.options.at:
            return a.astype(np.int64)
        return a


class BadSourceOptions(SimOptions):
    kind: str = "bad_src"
    mode: str = "none"
    at: int = 1


class BadSource(SimSource):
    kind = "bad_src"
    Options = BadSourceOptions

    def steps(self):
        o = self.options
        for k, step in enumerate(super().steps()):
            if k == o.at:
                if o.mode == "z43":  # 4 triples with 6 ids: 12 numbers that would read as 6 pairs
                    step = Step(step.t, step.controls, np.ones((4, 3)), np.arange(6))
                elif o.mode == "controls2":
                    step = Step(step.t, np.ones((4, 2)), step.z, step.ids)
                elif o.mode == "ids_frac":
                    step = Step(step.t, step.controls, step.z, np.arange(len(step.z)) + 0.5)
                elif o.mode == "t_text":
                    step = Step("soon", step.controls, step.z, step.ids)
                elif o.mode == "jump":  # odometry that says the vehicle stood still, observations that it did not
                    step = Step(step.t, np.zeros((0, 3)), step.z, step.ids)
                else:
                    act(o.mode, "steps")
            yield step


class BadSensorOptions(SensorOptions):
    kind: str = "bad_sensor"
    mode: str = "none"
    at: int = 1


class BadSensor(Sensor):
    """Passes the source's observations through, and spoils them at call `at`."""

    kind = "bad_sensor"
    Options = BadSensorOptions
    modality = "boundary"

    def __init__(self, options, config):
        super().__init__(options, config)
        self.calls = 0

    def observe(self, step, predicted):
        k, self.calls = self.calls, self.calls + 1
        z = np.array(step.z, float).reshape(-1, 2)
        if k == self.options.at:
            if self.options.mode == "nan":
                z[:, 0] = np.nan
            elif self.options.mode == "huge":
                z[:, 0] = 1e300
            elif self.options.mode == "shape":
                z = np.ones((len(z), 5))
            elif self.options.mode == "shift":  # every range 30 m longer: the landmarks say the vehicle jumped
                z[:, 0] += 30.0
            else:
                act(self.options.mode, "observe")
        return Observations(z, None if step.ids is None else np.asarray(step.ids))


class BadSink(Sink):
    """A sink of every run while BOUNDARY_SINK is set (HOOK:MODE)."""

    name = "bad_sink"

    @classmethod
    def wants(cls, config, out):
        return bool(os.environ.get("BOUNDARY_SINK"))

    def _maybe(self, hook):
        where, _, mode = os.environ.get("BOUNDARY_SINK", "").partition(":")
        if where == hook:
            act(mode, hook)

    def __init__(self, config, out):
        super().__init__(config, out)
        self._maybe("__init__")

    def on_start(self, info):
        self._maybe("on_start")

    def on_step(self, record):
        self._maybe("on_step")

    def on_finish(self, result):
        self._maybe("on_finish")


@hookimpl
def register_backends(register):
    register(BadBackend)
    register(BadDevice)


@hookimpl
def register_sources(register):
    register(BadSource)


@hookimpl
def register_sensors(register):
    register(BadSensor)


@hookimpl
def register_sinks(register):
    register(BadSink)
'''

IMPORT_PLUGINS = {  # a second distribution: plugins whose import exits or prints
    "boundary_exits_at_import": "import sys\nsys.exit(0)\n",
    "boundary_odd_at_import": "class Odd(BaseException):\n    pass\n\nraise Odd('at import')\n",
    "boundary_prints_at_import": "print('IMPORT NOISE ON STDOUT')\n",
}


def _dist(root: Path, name: str, modules: dict[str, str]) -> None:
    for module, text in modules.items():
        (root / f"{module}.py").write_text(text)
    info = root / f"{name.replace('-', '_')}-0.1.dist-info"
    info.mkdir()
    (info / "METADATA").write_text(f"Metadata-Version: 2.1\nName: {name}\nVersion: 0.1\n")
    eps = "".join(f"{m.removeprefix('boundary_') or m} = {m}\n" for m in modules)
    (info / "entry_points.txt").write_text(f"[slamcore]\n{eps}")


@pytest.fixture(scope="module")
def plugin_root(tmp_path_factory) -> Path:
    root = tmp_path_factory.mktemp("boundary_plugins")
    _dist(root, DIST, {"boundary_plugin": PLUGIN})
    return root


@pytest.fixture
def plugins(plugin_root, monkeypatch):
    """The test distribution on sys.path and in the process's registry (the built-ins' again after)."""
    from slamcore import plugins as mod

    monkeypatch.syspath_prepend(str(plugin_root))
    mod.get_registry(reload=True)
    yield plugin_root
    sys.path.remove(str(plugin_root)) if str(plugin_root) in sys.path else None
    mod.get_registry(reload=True)


def invoke(argv: list[str]) -> tuple[int | None, str, str]:
    """`slamcore ARGV` in this process: exit code, stdout and stderr (a SystemExit that escapes is its code)."""
    from slamcore.cli import main

    saved = {s: signal.getsignal(s) for s in (signal.SIGINT, signal.SIGTERM)}
    out, err = io.StringIO(), io.StringIO()
    try:
        with contextlib.redirect_stderr(err), contextlib.redirect_stdout(out):
            try:
                code = main(argv)
            except SystemExit as exc:
                code = exc.code if isinstance(exc.code, int) else -1
    finally:
        for s, h in saved.items():
            signal.signal(s, h)
    return code, out.getvalue(), err.getvalue()


def one_error(stderr: str) -> str:
    """The one `slamcore: error:` line (and no traceback)."""
    assert "Traceback" not in stderr, stderr
    errors = [ln for ln in stderr.splitlines() if ln.startswith("slamcore: error: ")]
    assert len(errors) == 1, stderr
    return errors[0]


def finished(out: Path, steps: int | None = None) -> dict:
    """The run's folder is in place (no .partial), its summary.json strict JSON holding the error, and its
    run.mcap a whole log (its summary section read) whose recorded summary says the same."""
    from slamcore.record.reader import info, read_log

    assert out.is_dir() and not out.with_name(out.name + ".partial").exists()
    text = (out / "summary.json").read_text()
    summary = json.loads(text, parse_constant=lambda c: pytest.fail(f"summary.json holds {c}"))
    assert summary["error"], summary
    if steps is not None:
        assert summary["steps"] == steps
        assert len((out / "trajectory.tum").read_text().splitlines()) == steps
    recorded = info(out / "run.mcap")  # its summary section and metadata read: the log was closed whole
    assert json.loads(recorded["summary"])["error"] == summary["error"]
    assert sum(1 for _ in read_log(out / "run.mcap").steps()) == summary["steps"]
    return summary


def run_args(out: Path, *sets: str, config: str = SIM) -> list[str]:
    args = ["run", config, "--out", str(out), "--set", "output.sinks.plot=false", "--set", "steps=4"]
    for s in sets:
        args += ["--set", s]
    return args


# ---- rule 2: a backend's blocks and moves --------------------------------------------------------------------

@pytest.mark.parametrize("mode, what", [("raise", "ValueError: boom in FB3"), ("exit0", "called sys.exit(0)"),
                                        ("exit3", "called sys.exit(3)"), ("odd", "Odd: odd one")])
def test_a_backend_block_that_raises_or_exits_ends_the_run_in_one_line_with_its_outputs(plugins, tmp_path, mode,
                                                                                       what):
    out = tmp_path / "o"
    code, stdout, stderr = invoke(run_args(out, "backends.default=bad", f"backends.options.bad.mode={mode}",
                                           "backends.options.bad.at=2"))
    line = one_error(stderr)
    assert code == 1
    assert "backend 'bad' (class boundary_plugin.BadBackend, plugin 'plugin' of slamcore-boundary-test) failed in " \
           f"FB3: {what}" in line, line
    summary = finished(out, steps=2)  # steps 0 and 1 were whole; step 2 failed in its FB3
    assert what in summary["error"] and stdout == ""


def test_a_backend_that_prints_keeps_stdout_for_json(plugins, tmp_path):
    code, stdout, stderr = invoke(run_args(tmp_path / "o", "backends.default=bad", "backends.options.bad.mode=print",
                                           "backends.options.bad.block=FB1") + ["--json"])
    assert code == 0, stderr
    assert json.loads(stdout)["steps"] == 4  # stdout is the summary alone
    assert stderr.count("PLUGIN NOISE ON STDOUT") == 4


def test_the_same_line_through_replay_and_bench(plugins, tmp_path):
    """Other commands that step a filter go through the same boundary: `replay` of a log (its own writers
    finished), and `bench` (no sinks at all), each one line naming the backend and block, exit 1."""
    first = tmp_path / "first"
    assert invoke(run_args(first))[0] == 0
    out = tmp_path / "re"
    code, _, stderr = invoke(["replay", str(first / "run.mcap"), "-o", str(out), "--set", "output.sinks.plot=false",
                              "--set", "backends.default=bad", "--set", "backends.options.bad.mode=exit0",
                              "--set", "backends.options.bad.block=FB2", "--set", "backends.options.bad.at=1"])
    line = one_error(stderr)
    assert code == 1 and "backend 'bad' (class boundary_plugin.BadBackend" in line and "failed in FB2: called " \
        "sys.exit(0)" in line, line
    finished(out, steps=1)
    code, stdout, stderr = invoke(["bench", "--backends", "bad", "--particles", "16", "--steps", "3", "--repeats",
                                   "1", "--set", "backends.options.bad.mode=raise", "--set",
                                   "backends.options.bad.block=FB4"])
    line = one_error(stderr)
    assert code == 1 and "backend 'bad'" in line and "failed in FB4: ValueError: boom in FB4" in line, line


@pytest.mark.parametrize("backend, hook", [("bad", "FB1"), ("bad_dev", "download of 'pose'")])
def test_a_field_of_the_wrong_dtype_is_refused_where_the_backend_hands_it_over(plugins, tmp_path, backend, hook):
    """A host-resident backend that stores the pose as int64, or a device backend that sends it back as int64:
    one line naming the field and the schema's dtype, not a 0% map with exit 0."""
    out = tmp_path / "o"
    code, _, stderr = invoke(run_args(out, f"backends.default={backend}", f"backends.options.{backend}.mode=int_pose",
                                      f"backends.options.{backend}.block=FB1", f"backends.options.{backend}.at=1"))
    line = one_error(stderr)
    assert code == 1
    assert f"backend '{backend}'" in line and f"wrote field 'pose' in {hook} as int64" in line
    assert "float64" in line and "slamcore.state.SCHEMA" in line
    finished(out, steps=1)


def test_a_builtin_backends_own_failure_is_named_the_same_way(tmp_path, monkeypatch):
    """The built-in numpy backend is a plugin like any other: a bug in one of its kernels is one line naming it and
    the block (here a kernel made to overflow an int32, as existence_initial=99999999999 once did)."""
    from slamcore.reference import backend as ref

    def overflow(spec, state, inputs):
        state["lm_exist"][0, 0] = 2**40

    real = ref.kernel
    monkeypatch.setattr(ref, "kernel", lambda spec, block: overflow if block == "FB4" else real(spec, block))
    out = tmp_path / "o"
    code, _, stderr = invoke(run_args(out))
    line = one_error(stderr)
    assert code == 1 and "backend 'numpy' (class slamcore.reference.backend.NumpyBackend, built-in plugin 'numpy')" \
        " failed in FB4: OverflowError" in line, line
    finished(out, steps=0)


# ---- rule 2: a source's steps, a sensor's observe, a sink's hooks ----------------------------------------------

@pytest.mark.parametrize("mode, what", [("raise", "failed in steps (reading step 1): ValueError: boom in steps"),
                                        ("exit0", "failed in steps (reading step 1): called sys.exit(0)"),
                                        ("z43", "returned observations z of shape (4, 3), not (n, 2) at step 1"),
                                        ("controls2", "returned controls of shape (4, 2), not (n, 3) at step 1"),
                                        ("ids_frac", "returned landmark ids that are not integers"),
                                        ("t_text", "returned a time that is not a number ('soon') at step 1")])
def test_a_source_that_fails_or_returns_what_the_filter_cannot_use(plugins, tmp_path, mode, what):
    out = tmp_path / "o"
    code, _, stderr = invoke(run_args(out, "source.kind=bad_src", f"source.mode={mode}"))
    line = one_error(stderr)
    assert code == 1
    assert "source 'bad_src' (class boundary_plugin.BadSource, plugin 'plugin' of slamcore-boundary-test)" in line
    assert what in line, line
    finished(out, steps=1)


@pytest.mark.parametrize("mode, what", [("raise", "failed in observe: ValueError: boom in observe"),
                                        ("exit0", "failed in observe: called sys.exit(0)"),
                                        ("nan", "returned NaN or infinite observations at step 1"),
                                        ("shape", "returned observations z of shape")])
def test_a_sensor_that_fails_or_returns_nan_is_one_line(plugins, tmp_path, mode, what):
    out = tmp_path / "o"
    code, _, stderr = invoke(run_args(out, "sensor.kind=bad_sensor", f"sensor.mode={mode}"))
    line = one_error(stderr)
    assert code == 1 and "sensor 'bad_sensor' (class boundary_plugin.BadSensor" in line and what in line, line
    finished(out, steps=1)


@pytest.mark.parametrize("hook, steps", [("__init__", 0), ("on_start", 0), ("on_step", 1), ("on_finish", 4)])
@pytest.mark.parametrize("mode, what", [("raise", "ValueError: boom in"), ("exit0", "called sys.exit(0)")])
def test_a_sink_that_fails_in_any_hook_leaves_the_other_sinks_finished(plugins, tmp_path, monkeypatch, hook, steps,
                                                                       mode, what):
    monkeypatch.setenv("BOUNDARY_SINK", f"{hook}:{mode}")
    out = tmp_path / "o"
    code, _, stderr = invoke(run_args(out))
    line = one_error(stderr)
    assert code == 1
    assert f"sink 'bad_sink' (class boundary_plugin.BadSink, plugin 'plugin' of {DIST}) failed in {hook}: " \
           f"{what}" in line, line
    if hook == "on_finish":  # the files sink finished before it: summary.json has the steps, not the error
        s = json.loads((out / "summary.json").read_text())
        assert s["steps"] == 4 and not out.with_name("o.partial").exists()
    else:
        finished(out, steps=steps)


def test_plugin_imports_that_exit_or_print_leave_the_command_and_its_json(tmp_path, monkeypatch):
    root = tmp_path / "imports"
    root.mkdir()
    _dist(root, "slamcore-boundary-imports", IMPORT_PLUGINS)
    r = run_cli("plugins", "--json", env={"PYTHONPATH": os.pathsep.join([str(root), os.environ.get("PYTHONPATH",
                                                                                                   "")])})
    assert r.returncode == 0, r.stderr
    listed = {p["plugin"]: p for p in json.loads(r.stdout) if p["distribution"] == "slamcore-boundary-imports"}
    assert not listed["exits_at_import"]["loaded"] and "SystemExit" in listed["exits_at_import"]["reason"]
    assert not listed["odd_at_import"]["loaded"] and "Odd: at import" in listed["odd_at_import"]["reason"]
    assert listed["prints_at_import"]["loaded"]
    assert "IMPORT NOISE ON STDOUT" in r.stderr and "Traceback" not in r.stderr


def test_os_exit_in_a_block_is_contained_like_sys_exit(plugin_root, tmp_path):
    """A plugin's os._exit(0) inside one of its calls ends that call, not slamcore: one line naming the plugin,
    the hook and os._exit, exit 1 (never the plugin's 0), the outputs finished with the steps before it."""
    env = {"PYTHONPATH": os.pathsep.join([str(plugin_root), os.environ.get("PYTHONPATH", "")])}
    out = tmp_path / "o"
    r = run_cli("run", SIM, "--out", str(out), "--set", "output.sinks.plot=false", "--set", "steps=60",
                "--set", "backends.default=bad",
                "--set", "backends.options.bad.mode=osexit", "--set", "backends.options.bad.at=50", env=env)
    line = one_error(r.stderr)
    assert r.returncode == 1 and "backend 'bad'" in line and "called os._exit(0)" in line, r.stderr
    assert not out.with_name("o.partial").exists()
    summary = json.loads((out / "summary.json").read_text())
    assert "os._exit(0)" in summary["error"] and 0 < summary["steps"] <= 50
    r = run_cli("info", "--verify", str(out / "run.mcap"))
    assert r.returncode == 0, r.stderr  # a whole log


def test_os_exit_outside_a_plugin_call_and_in_a_forked_child_is_the_real_one(tmp_path):
    """The guard is for plugin calls in slamcore's own process: a forked child (multiprocessing ends its workers
    with os._exit) and code outside the calls exit for real."""
    code = ("import os, sys\n"
            "from slamcore.boundary import contained\n"
            "with contained('x', 'h'):\n"
            "    pid = os.fork()\n"
            "    if pid == 0:\n"
            "        os._exit(7)\n"
            "    _, status = os.waitpid(pid, 0)\n"
            "print(os.waitstatus_to_exitcode(status), flush=True)\n"
            "os._exit(5)\n")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert r.returncode == 5 and r.stdout.strip() == "7", r.stderr


# ---- rule 2: exceptions that are not slamcore's own, and the bounds that refuse them up front ------------------

@pytest.mark.parametrize("setting", ["filter.existence_initial=99999999999", "filter.existence_miss=3000000000",
                                     "backends.options.cpu_mp.stall_s=1e10"])
def test_values_that_overflowed_an_int32_or_a_timeout_are_refused_up_front(tmp_path, setting):
    out = tmp_path / "o"
    code, _, stderr = invoke(run_args(out, setting))
    line = one_error(stderr)
    assert code == 2 and setting.split("=")[0] in line and "less than or equal to" in line
    assert not out.exists() and not out.with_name("o.partial").exists()


def test_an_exception_of_slamcores_own_code_is_one_line_exit_1(tmp_path, monkeypatch):
    """Outside any plugin call (here the estimate), an unexpected exception is one line, exit 1, and the
    outputs are finished as after any runtime failure."""
    from slamcore.session import Session

    def broken(self):
        raise ZeroDivisionError("made for the test")

    monkeypatch.setattr(Session, "estimate", broken)
    out = tmp_path / "o"
    code, _, stderr = invoke(run_args(out))
    line = one_error(stderr)
    assert code == 1 and "unexpected ZeroDivisionError: made for the test" in line
    assert finished(out, steps=0)["error"].startswith("unexpected ZeroDivisionError")
    monkeypatch.setattr("slamcore.config.load_config", lambda *a: (_ for _ in ()).throw(KeyError("cfg")))
    code, _, stderr = invoke(["run", SIM])  # before any run: the command's own door
    assert code == 1 and "unexpected KeyError: 'cfg'" in one_error(stderr)


# ---- rule 3: plausibility ------------------------------------------------------------------------------------

def test_a_tiny_range_noise_stops_at_once_not_with_a_5_km_error(tmp_path):
    out = tmp_path / "o"
    code, _, stderr = invoke(["run", SIM, "--out", str(out), "--set", "output.sinks.plot=false",
                              "--set", "measurement.sigma_range=1e-30"])
    line = one_error(stderr)
    assert code == 1 and line.startswith("slamcore: error: step 0 (t=0.100): ")
    assert "landmark covariances" in line and "not positive definite" in line and "measurement.sigma_" in line
    finished(out, steps=0)


@pytest.mark.parametrize("estimate", ["cluster", "mean"])
def test_a_jump_beyond_the_odometry_is_stopped(plugins, tmp_path, estimate):
    """A backend that moves every particle 100 m in one step of 0.1 m of odometry (finite, and absurd): one line
    naming the step, how far the estimate moved and the bound, not a diverged answer with exit 0."""
    out = tmp_path / "o"
    code, _, stderr = invoke(run_args(out, "backends.default=bad", "backends.options.bad.mode=teleport",
                                      "backends.options.bad.block=FB5", "backends.options.bad.at=3",
                                      f"filter.estimate={estimate}"))
    line = one_error(stderr)
    assert code == 1 and line.startswith("slamcore: error: step 3 (t=0.400): the estimate moved 100 m in one step,"), \
        line
    moved, allowed = (float(line.split(w)[1].split(" m")[0]) for w in ("moved ", "allows "))
    assert allowed < 3  # 0.1 m travelled, its noise, 2 m of margin
    finished(out, steps=3)


def test_the_pose_bound_is_the_odometrys_path_and_its_noise():
    """travel = sum |delta_s| of the readings, sigma from the motion model's noise through d(delta_s)/du."""
    from slamcore.health import Health

    class Motion:  # a model of unit wheels, std 0.1 a reading
        def displacement(self, u):
            return u[..., 0], np.zeros(u.shape[:-1])

        def displacement_jacobian(self, u):
            return np.broadcast_to(np.array([[1.0, 0.0], [0.0, 1.0]]), u.shape[:-1] + (2, 2))

        def control_std(self, u):
            return np.full(u.shape[:-1] + (2,), 0.1)

    h = Health.__new__(Health)
    h.motion = Motion()
    travel, sigma = h.travel(np.array([[1.0, 0, 0.1], [-2.0, 0, 0.1]]))
    assert travel == pytest.approx(3.0) and sigma == pytest.approx(math.sqrt(0.02))


@pytest.mark.parametrize("value", ["1e-5", "1e-30"])
def test_absurd_measurement_noise_never_exits_0_with_a_diverged_answer(tmp_path, value):
    out = tmp_path / "o"
    code, _, stderr = invoke(["run", SIM, "--out", str(out), "--set", "output.sinks.plot=false",
                              "--set", f"measurement.sigma_range={value}"])
    line = one_error(stderr)
    assert code == 1 and ("moved" in line or "not positive definite" in line), line
    if "moved" in line:
        assert "the odometry allows" in line and "the filter diverged" in line
    finished(out)


@pytest.mark.parametrize("mode, what", [("huge", "not finite"),
                                        ("nan", "NaN or infinite observations")])
def test_a_sensor_of_nan_or_1e300_never_gives_nan_landmarks_with_exit_0(plugins, tmp_path, mode, what):
    out = tmp_path / "o"
    code, _, stderr = invoke(run_args(out, "sensor.kind=bad_sensor", f"sensor.mode={mode}"))
    line = one_error(stderr)
    assert code == 1 and "step 1" in line and what in line, line
    finished(out, steps=1)


def test_nan_log_weights_are_stopped(plugins, tmp_path):
    out = tmp_path / "o"
    code, _, stderr = invoke(run_args(out, "backends.default=bad", "backends.options.bad.mode=nan_weight",
                                      "backends.options.bad.block=FB5", "backends.options.bad.at=2",
                                      "filter.estimate=mean"))
    line = one_error(stderr)
    assert code == 1 and "step 2" in line and ("NaN log-weights" in line or "log_weight" in line), line
    finished(out, steps=2)


def test_a_covariance_that_is_not_positive_definite_is_named():
    from slamcore.health import _not_spd

    good = np.array([[1.0, 0.2], [0.2, 1.0]])
    singular = np.zeros((3, 3))  # a step without odometry: R = 0, positive semi-definite
    assert not _not_spd(good, strict=True).any() and not _not_spd(singular, strict=False).any()
    assert _not_spd(singular, strict=True).all()  # a landmark's must be definite
    assert _not_spd(np.array([[1.0, 2.0], [2.0, 1.0]]), strict=False).all()  # eigenvalue -1
    assert _not_spd(np.array([[1.0, 0.5], [0.0, 1.0]]), strict=False).all()  # not symmetric
    assert _not_spd(np.array([[np.inf, 0], [0, 1.0]]), strict=False).all()
    assert list(_not_spd(np.stack([good, -good, good]), strict=True)) == [False, True, False]


def test_the_pose_covariance_check_in_closed_form_is_the_eigenvalue_one():
    """`_not_psd3` (a step's pose covariances, eigenvalues in closed form) against numpy's eigvalsh through
    `_not_spd`, on random covariances of scales 1e-6..10 whose smallest eigenvalue lies within 1% to 10^-4 of
    the tolerance (-PSD_TOLERANCE x the largest), either side, and on hand cases."""
    from slamcore.health import PSD_TOLERANCE, _not_psd3, _not_spd

    rng = np.random.default_rng(7)
    for n in range(3000):
        q = np.linalg.qr(rng.normal(size=(3, 3)))[0]
        eig = np.abs(rng.normal(size=3)) * 10.0 ** rng.uniform(-6, 1, 3)
        eig[n % 3] = -PSD_TOLERANCE * eig.max() * (1 + rng.choice([-1, 1]) * 10 ** rng.uniform(-4, -2))
        cov = q @ np.diag(eig) @ q.T
        cov = 0.5 * (cov + cov.T)
        assert _not_psd3(cov) == bool(_not_spd(cov[None], strict=False)[0]) == (eig.min() < -PSD_TOLERANCE * eig.max())
    assert not _not_psd3(np.zeros((3, 3))) and not _not_psd3(np.diag([1.0, 2.0, 0.0]))  # singular is allowed
    assert _not_psd3(np.diag([1.0, 2.0, -1.0])) and _not_psd3(np.full((3, 3), np.nan))
    assert _not_psd3(np.array([[1.0, 0.5, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]]))  # not symmetric


def test_summary_json_is_strict_json_and_names_what_was_not_finite():
    from slamcore.evaluate import RunSummary

    s = RunSummary(steps=1, particles=1, seed=1, backends={}, block_ms={"FB1": math.nan}, transfer_ms={},
                   transfer_bytes=0, transfer_bytes_by_block={}, ate_rmse_m=math.inf, pose_nees_mean=math.nan)
    data = s.dump()
    json.dumps(data, allow_nan=False)  # raises on a bare NaN or Infinity
    assert data["ate_rmse_m"] is None and data["pose_nees_mean"] is None and data["block_ms"]["FB1"] is None
    assert data["non_finite"] == ["ate_rmse_m", "pose_nees_mean", "block_ms.FB1"]
    s = RunSummary(steps=1, particles=1, seed=1, backends={}, block_ms={}, transfer_ms={}, transfer_bytes=0,
                   transfer_bytes_by_block={}, ate_rmse_m=math.inf, max_jump_m=math.nan)
    data = s.dump()
    again = RunSummary.model_validate(json.loads(json.dumps(data, allow_nan=False))).dump()
    assert again == data and data["non_finite"] == ["ate_rmse_m", "max_jump_m"]  # a recorded summary reads back


# ---- rule 2: what a backend and a source hand back (issue 27: #49, #51, #53, #63, #67, #70) -------------------

HANDS = '''
import sys

import numpy as np

from slamcore import hookimpl
from slamcore.backend import BackendOptions, Deferred
from slamcore.reference.backend import NumpyBackend
from slamcore.sensor import Observations, Sensor, SensorOptions
from slamcore.sources import Step
from slamcore.sources.sim import SimOptions, SimSource

OUTPUTS = {  # mode -> (block, what it returns instead of the reference's outputs)
    "neff_text": ("FB5", lambda out: {"neff": "lots", "resampled": False}),
    "resampled_text": ("FB5", lambda out: {**out, "resampled": "yes"}),
    "neff_alone": ("FB5", lambda out: {"neff": out["neff"]}),
    "removed_negative": ("FB3", lambda out: {"removed": -1}),
    "unknown_key": ("FB1", lambda out: {"speed": 3.0}),
    "not_a_dict": ("FB4", lambda out: [1, 2]),
    "deferred_text": ("FB5", lambda out: {"neff": Deferred(lambda: "lots"), "resampled": False}),
}


class HandsOptions(BackendOptions):
    mode: str = "none"
    at: int = 1


class Hands(NumpyBackend):
    """The reference, host-resident, that hands back what it should not from step `at`."""

    name = "hands"
    Options = HandsOptions

    def refuses(self, block, spec):
        if self.options.mode == "refuses_raise":
            raise RuntimeError("refuses broke")
        return super().refuses(block, spec)

    def bind(self, spec, state):
        if self.options.mode == "bind_raise":
            raise RuntimeError("bind broke")
        if self.options.mode == "bind_exit":
            sys.exit(0)
        super().bind(spec, state)

    def compute(self, block, inputs):
        out = super().compute(block, inputs)
        o = self.options
        if inputs.step < o.at:
            return out
        if o.mode == "nan_fb5" and block == "FB5":  # FB5 cannot make a NaN from finite fields
            self.state.arrays["pose"][0, 0] = np.nan
        if o.mode == "nan_fb3" and block == "FB3":  # as a conforming FB3 overflows on finite input
            self.state.arrays["log_weight"][:] = np.nan
        if o.mode in OUTPUTS and OUTPUTS[o.mode][0] == block:
            return OUTPUTS[o.mode][1](out)
        return out


class HandsDevice(Hands):
    """Not host-resident: its fields come back through download, log_weight as NaN from step `at`."""

    name = "hands_dev"
    host_resident = False

    def begin_step(self, inputs):
        self.k = inputs.step

    def download(self, name):
        a = super().download(name)
        if name == "log_weight" and self.options.mode == "nan_download" and self.k >= self.options.at:
            return np.full_like(a, np.nan)
        return a


class HandsSourceOptions(SimOptions):
    kind: str = "hands_src"
    mode: str = "none"
    at: int = 1
    path: str | None = None


class HandsSource(SimSource):
    kind = "hands_src"
    Options = HandsSourceOptions

    def steps(self):
        o, last = self.options, None
        for k, step in enumerate(super().steps()):
            if k == o.at:
                ids = None if step.ids is None else np.asarray(step.ids)
                if o.mode == "truth7":
                    step = Step(step.t, step.controls, step.z, step.ids, truth=np.ones(7))
                elif o.mode == "truth_nan":
                    step = Step(step.t, step.controls, step.z, step.ids, truth=np.array([np.nan, 0.0, 0.0]))
                elif o.mode == "raw_list":
                    step = Step(step.t, step.controls, step.z, step.ids, step.truth, raw=[1, 2])
                elif o.mode == "ids_negative":
                    step = Step(step.t, step.controls, step.z, -1 - ids, step.truth)
                elif o.mode == "ids_huge":
                    step = Step(step.t, step.controls, step.z, ids + 2**31, step.truth)
                elif o.mode == "t_repeat":  # the previous step's time, with odometry since it
                    step = Step(last.t, step.controls, step.z, step.ids, step.truth)
                elif o.mode == "t_repeat_still":  # the previous step's time, no odometry: more observations
                    step = Step(last.t, np.zeros((0, 3)), step.z, step.ids, step.truth)
            last = step
            yield step


class HandsSensorOptions(SensorOptions):
    kind: str = "hands_sensor"
    mode: str = "none"


class HandsSensor(Sensor):
    """Passes the source's observations through with ids made negative."""

    kind = "hands_sensor"
    Options = HandsSensorOptions
    modality = "hands"

    def observe(self, step, predicted):
        z = np.array(step.z, float).reshape(-1, 2)
        ids = None if step.ids is None else np.asarray(step.ids)
        return Observations(z, -1 - ids if self.options.mode == "ids_negative" and ids is not None else ids)


@hookimpl
def register_backends(register):
    register(Hands)
    register(HandsDevice)


@hookimpl
def register_sources(register):
    register(HandsSource)


@hookimpl
def register_sensors(register):
    register(HandsSensor)
'''
HANDS_DIST = "slamcore-boundary-hands"
HANDS_WHO = f"(class boundary_hands.{{}}, plugin 'hands' of {HANDS_DIST})"


def installed(root: Path, monkeypatch):
    """A test distribution under `root` on sys.path and in the registry while a test runs (the built-ins' after)."""
    from slamcore import plugins as mod

    monkeypatch.syspath_prepend(str(root))
    mod.get_registry(reload=True)
    yield root
    mod.get_registry(reload=True)


@pytest.fixture(scope="module")
def hands_root(tmp_path_factory) -> Path:
    root = tmp_path_factory.mktemp("boundary_hands")
    _dist(root, HANDS_DIST, {"boundary_hands": HANDS})
    return root


@pytest.fixture
def hands(hands_root, monkeypatch):
    """The `hands` distribution on sys.path and in the registry (the built-ins' again after)."""
    yield from installed(hands_root, monkeypatch)


def _bench(*sets: str) -> list[str]:
    args = ["bench", "--backends", "hands", "--particles", "16", "--steps", "3", "--repeats", "1"]
    for s in sets:
        args += ["--set", s]
    return args


@pytest.mark.parametrize("where, sets, what", [
    ("FB5 on the host", ["backends.default=hands", "backends.options.hands.mode=nan_fb5"],
     "backend 'hands' " + HANDS_WHO.format("Hands") + " wrote field 'pose' in FB5 at step 1 (t=0.200) with 1 NaN"),
    ("FB5's download", ["backends.FB5=hands_dev", "backends.options.hands_dev.mode=nan_download"],
     "backend 'hands_dev' " + HANDS_WHO.format("HandsDevice") + " wrote field 'log_weight' in FB5 at step 1 "
     "(t=0.200) (as its download of 'log_weight' sent it) with 100 NaN")])
def test_a_backend_that_hands_back_nan_from_finite_fields_is_named(hands, tmp_path, where, sets, what):
    """#49: FB5 normalises finite log-weights and copies particles, so a NaN it hands back from finite fields
    (written on the host, or sent back by its download) is its backend's: the line names it, the block and the
    field, not the blocks that compute the field."""
    out = tmp_path / "o"
    code, _, stderr = invoke(run_args(out, *sets))
    line = one_error(stderr)
    assert code == 1 and what in line, line
    assert "written by FB2/FB3" not in line and "SLAMCORE_PLUGINS=-slamcore-boundary-hands:hands" in line
    finished(out, steps=1)


@pytest.mark.parametrize("backend", ["hands", "hands_dev"])
def test_a_conforming_overflow_stays_the_health_checks(hands, tmp_path, backend):
    """Non-finite weights out of FB3 (which finite input can overflow) are no backend's fault by this rule: FB5
    was handed them. They are stopped going into FB5, which would reset them to -log M and hide them: seen on the
    host, or (a device's own fields) by FB5's N_eff, with the health check's kind of line."""
    out = tmp_path / "o"
    code, _, stderr = invoke(run_args(out, f"backends.default={backend}", f"backends.options.{backend}.mode=nan_fb3",
                                      "filter.estimate=mean"))
    line = one_error(stderr)
    assert code == 1 and "step 1 (t=0.200): the estimate is not finite going into FB5; non-finite: log_weight " \
        "(written by FB2/FB3" in line, line
    assert f"backend '{backend}'" not in line and "wrote field" not in line, line
    finished(out, steps=1)


@pytest.mark.parametrize("mode, what", [
    ("neff_text", "returned neff='lots' (str) from FB5 at step 1 (t=0.200), not a real number"),
    ("resampled_text", "returned resampled='yes' (str) from FB5 at step 1 (t=0.200), not True or False"),
    ("neff_alone", "returned neff without resampled from FB5"),
    ("removed_negative", "returned removed=-1 (int) from FB3 at step 1 (t=0.200), not a whole number >= 0"),
    ("unknown_key", "returned output 'speed' from FB1 at step 1 (t=0.200), which returns none"),
    ("not_a_dict", "returned a list from FB4 at step 1 (t=0.200), not a dict of its outputs (map_drops)")])
def test_what_a_block_returns_is_checked_where_it_comes_in(hands, tmp_path, mode, what):
    """#53: a block's outputs are checked against the keys and kinds it may return, in one line naming the
    backend and the block, not a sink's ValueError later; through `run` and through `bench` (no sinks)."""
    out = tmp_path / "o"
    code, _, stderr = invoke(run_args(out, "backends.default=hands", f"backends.options.hands.mode={mode}"))
    line = one_error(stderr)
    assert code == 1 and "backend 'hands' " + HANDS_WHO.format("Hands") in line and what in line, line
    assert "sink" not in line
    finished(out, steps=1)
    code, _, stderr = invoke(_bench(f"backends.options.hands.mode={mode}"))
    line = one_error(stderr)
    assert code == 1 and "backend 'hands'" in line and what.split(" at step")[0] in line, line


def test_a_deferred_output_is_checked_once_it_is_known(hands, tmp_path):
    """Under `backends.sync: step` a block's outputs may be Deferred: checked when the step resolves them, naming
    the backend and the block all the same."""
    out = tmp_path / "o"
    code, _, stderr = invoke(run_args(out, "backends.default=hands", "backends.options.hands.mode=deferred_text",
                                      "backends.sync=step"))
    line = one_error(stderr)
    assert code == 1 and "backend 'hands'" in line and "returned neff='lots' (str) from FB5 at step 1" in line, line
    finished(out, steps=1)


@pytest.mark.parametrize("mode, hook, what", [("bind_raise", "bind", "RuntimeError: bind broke"),
                                              ("bind_exit", "bind", "called sys.exit(0)"),
                                              ("refuses_raise", "refuses('FB1')", "RuntimeError: refuses broke")])
def test_a_backend_that_fails_before_the_first_step_still_finishes_the_outputs(hands, tmp_path, mode, hook, what):
    """#51: `bind` and `refuses` are contained calls like the blocks: one line naming the backend and the hook,
    exit 1, and the outputs finished with no steps (summary.json holds the error, run.mcap whole); so too through
    `bench`, which has no outputs."""
    out = tmp_path / "o"
    code, stdout, stderr = invoke(run_args(out, "backends.default=hands", f"backends.options.hands.mode={mode}"))
    line = one_error(stderr)
    assert code == 1 and f"backend 'hands' {HANDS_WHO.format('Hands')} failed in {hook}: {what}" in line, line
    assert "this is a bug" not in line and stdout == ""
    assert what in finished(out, steps=0)["error"]
    code, _, stderr = invoke(_bench(f"backends.options.hands.mode={mode}"))
    assert code == 1 and f"failed in {hook}: {what}" in one_error(stderr)


@pytest.mark.parametrize("mode, what", [
    ("truth7", "returned a ground-truth pose of shape (7,) (or not finite), not a finite (x, y, theta) of shape (3,)"),
    ("truth_nan", "returned a ground-truth pose of shape (3,) (or not finite)"),
    ("raw_list", "returned raw data that is a list, not a dict"),
    ("ids_negative", "outside 0 .. 2^31 - 1 (ids name landmarks; -1 marks a free map slot)"),
    ("ids_huge", "returned landmark id 21474836")])
def test_every_field_of_a_sources_step_is_checked_in_a_run_and_an_import(hands, tmp_path, mode, what):
    """#70, #63: every field of a source's Step (truth, raw, ids among them) is checked at the boundary, through
    `run` (outputs finished) and through `import` (no file left behind), each one line naming the source and step."""
    who = "source 'hands_src' " + HANDS_WHO.format("HandsSource")
    out = tmp_path / "o"
    code, _, stderr = invoke(run_args(out, "source.kind=hands_src", f"source.mode={mode}"))
    line = one_error(stderr)
    assert code == 1 and who in line and what in line and "at step 1 (t=0.200)" in line, line
    finished(out, steps=1)
    mcap = tmp_path / "i.mcap"
    (tmp_path / "data").mkdir()  # the dataset's folder: an import never writes into it
    code, _, stderr = invoke(["import", "hands_src", str(tmp_path / "data"), "-o", str(mcap), "--set",
                              f"source.mode={mode}",
                              "--set", "source.steps=4"])
    line = one_error(stderr)
    assert code == 1 and who in line and what in line, line
    assert not mcap.exists() and not any(p.name.startswith("i.mcap") for p in tmp_path.iterdir())


def test_a_sensors_ids_are_held_to_the_same_rule(hands, tmp_path):
    """#63 through the other door: a sensor's negative ids are refused as a source's are."""
    out = tmp_path / "o"
    code, _, stderr = invoke(run_args(out, "sensor.kind=hands_sensor", "sensor.mode=ids_negative"))
    line = one_error(stderr)
    assert code == 1 and "sensor 'hands_sensor'" in line and "landmark id -1, outside 0 .. 2^31 - 1" in line, line
    finished(out, steps=0)


def test_a_step_of_zero_duration_with_odometry_is_refused(hands, tmp_path):
    """#67: a repeated time with odometry since it (dt = 0, yet the readings span time) is one line naming the
    step, in a run and in an import; the same time without odometry (more observations then) runs."""
    out = tmp_path / "o"
    code, _, stderr = invoke(run_args(out, "source.kind=hands_src", "source.mode=t_repeat"))
    line = one_error(stderr)
    assert code == 1 and "step 1 (t=0.100): the same time as the previous step, yet its odometry spans" in line, line
    finished(out, steps=1)
    (tmp_path / "data").mkdir()  # the dataset's folder: an import never writes into it
    code, _, stderr = invoke(["import", "hands_src", str(tmp_path / "data"), "-o", str(tmp_path / "i.mcap"), "--set",
                              "source.mode=t_repeat", "--set", "source.steps=4"])
    assert code == 1 and "the same time as the previous step" in one_error(stderr)
    code, _, stderr = invoke(run_args(tmp_path / "still", "source.kind=hands_src", "source.mode=t_repeat_still"))
    assert code == 0, stderr
    assert json.loads((tmp_path / "still" / "summary.json").read_text())["steps"] == 4


# ---- rule 2: every source hook's return, availability(), a step's time, an image OpenCV refuses ---------------

HOOKS = '''
import os

import numpy as np

from slamcore import hookimpl
from slamcore.backend import Availability
from slamcore.reference.backend import NumpyBackend
from slamcore.sources import Step
from slamcore.sources.sim import SimOptions, SimSource

AVAILABILITY = {"true": True, "text": "yes", "none": None, "print": Availability(True, "printed")}


class HooksBackend(NumpyBackend):
    """The reference, whose availability() answers as BOUNDARY_AVAILABILITY says."""

    name = "hooks_be"

    @classmethod
    def availability(cls):
        mode = os.environ.get("BOUNDARY_AVAILABILITY", "")
        if mode == "print":
            print("AVAILABILITY NOISE ON STDOUT")
        return AVAILABILITY.get(mode, Availability(True, "ok"))


class HooksSourceOptions(SimOptions):
    kind: str = "hooks_src"
    mode: str = "none"
    path: str | None = None


class HooksSource(SimSource):
    """The simulator, one of whose hooks (the mode's prefix) returns what the Source contract does not allow."""

    kind = "hooks_src"
    Options = HooksSourceOptions

    def _mode(self, hook):
        mode = self.options.mode
        return mode.partition(":")[2] if mode.partition(":")[0] == hook else None

    def resolve_config(self, config):
        m = self._mode("resolve_config")
        return {"none": None, "dict": {"seed": 1}}.get(m, config) if m else super().resolve_config(config)

    def initial_pose(self):
        m = self._mode("initial_pose")
        if m == "raise":
            raise ValueError("no pose")
        return {"short": np.zeros(2), "nan": np.array([np.nan, 0, 0]), "text": "origin"}.get(m) if m \\
            else super().initial_pose()

    def landmarks(self):
        m = self._mode("landmarks")
        return {"triples": np.ones((4, 4)), "nan": np.full((2, 2), np.nan), "inf": np.array([[np.inf, 0.0]])}.get(m) \\
            if m else super().landmarks()

    def landmark_ids(self):
        m = self._mode("landmark_ids")
        lm = super().landmarks()
        return {"frac": np.arange(len(lm)) + 0.5, "short": np.arange(len(lm) - 1),
                "negative": -1 - np.arange(len(lm))}.get(m) if m else super().landmark_ids()

    def reference(self):
        m = self._mode("reference")
        return {"array": np.zeros((3, 3)), "shape": (np.arange(3.0), np.zeros((3, 3))),
                "nan": (np.array([0.0, np.nan]), np.zeros((2, 2)))}.get(m) if m else super().reference()

    def length(self):
        m = self._mode("length")
        if m == "raise":
            raise ZeroDivisionError("no length")
        return {"negative": -3, "text": "five", "bool": True, "float": 4.0}.get(m) if m else super().length()

    def steps(self):
        m = self._mode("t")
        for k, step in enumerate(super().steps()):
            if k == 2 and m:
                t = {"text": "0.3", "bool": True, "huge": 1e300, "beyond": 1e10, "inf": float("inf"),
                     "array": np.array([step.t])}[m]
                step = Step(t, step.controls, step.z, step.ids, step.truth)
            yield step


class HooksFB5(NumpyBackend):
    """The reference, host-resident, whose FB5 from step 1 spoils N_eff or the ancestors as BOUNDARY_FB5 says."""

    name = "hooks_fb5"

    def compute(self, block, inputs):
        out = super().compute(block, inputs)
        mode = os.environ.get("BOUNDARY_FB5", "")
        if block != "FB5" or inputs.step < 1:
            return out
        m = len(self.state.arrays["ancestor"])
        if mode == "neff_negative":
            return {**out, "neff": -5.0}
        if mode == "neff_beyond":
            return {**out, "neff": m + 1.0}
        if mode == "neff_rounded":  # M by a rounding: accepted
            return {**out, "neff": np.float32(m) * np.float32(1 + 1e-7)}
        if mode == "ancestors":  # in place, every one past the end, and said to have resampled
            self.state.arrays["ancestor"][:] += m + 5
            return {**out, "resampled": True}
        return out


class HooksFB5Device(HooksFB5):
    """Not host-resident: its ancestors reach the host by download (the best path fetches them)."""

    name = "hooks_fb5_dev"
    host_resident = False


@hookimpl
def register_backends(register):
    register(HooksBackend)
    register(HooksFB5)
    register(HooksFB5Device)


@hookimpl
def register_sources(register):
    register(HooksSource)
'''
HOOKS_DIST = "slamcore-boundary-hooks"
HOOKS_SRC = f"source 'hooks_src' (class boundary_hooks.HooksSource, plugin 'hooks' of {HOOKS_DIST})"


@pytest.fixture(scope="module")
def hooks_root(tmp_path_factory) -> Path:
    root = tmp_path_factory.mktemp("boundary_hooks")
    _dist(root, HOOKS_DIST, {"boundary_hooks": HOOKS})
    return root


@pytest.fixture
def hooks(hooks_root, monkeypatch):
    """The `hooks` distribution on sys.path and in the registry (the built-ins' again after)."""
    yield from installed(hooks_root, monkeypatch)


@pytest.mark.parametrize("mode", ["true", "text", "none"])
def test_an_availability_that_is_not_an_availability_is_one_line_naming_the_backend(hooks, tmp_path, monkeypatch,
                                                                                   mode):
    """availability() answering True (or a string, or None) is checked at the boundary, the one door
    (`slamcore.boundary.availability`) of a run, `bench` and `plugins`: the backend is unavailable with a reason
    naming its plugin; a run or a bench naming it is one line, exit 2, and no folder is made."""
    monkeypatch.setenv("BOUNDARY_AVAILABILITY", mode)
    out = tmp_path / "o"
    code, _, stderr = invoke(run_args(out, "backends.FB5=hooks_be"))
    line = one_error(stderr)
    assert code == 2 and "backend 'hooks_be' cannot run here: its availability() returned" in line, line
    assert "not a slamcore.Availability(ok, reason); fix backend 'hooks_be' (class boundary_hooks.HooksBackend" \
        in line, line
    assert not out.exists() and not out.with_name("o.partial").exists()
    code, _, stderr = invoke(["bench", "--backends", "hooks_be", "--particles", "16", "--steps", "3", "--repeats",
                              "1"])
    assert code == 2 and "its availability() returned" in one_error(stderr)
    code, stdout, stderr = invoke(["plugins", "--json"])
    assert code == 0 and "Traceback" not in stderr
    assert "its availability() returned" in stdout and "hooks_be" in stdout


def test_an_availability_that_prints_keeps_stdout(hooks, tmp_path, monkeypatch):
    """The availability() call is contained: what it prints goes to stderr, so `plugins --json` is JSON."""
    monkeypatch.setenv("BOUNDARY_AVAILABILITY", "print")
    code, stdout, stderr = invoke(["plugins", "--json"])
    assert code == 0 and "AVAILABILITY NOISE" not in stdout and "AVAILABILITY NOISE" in stderr
    json.loads(stdout)


@pytest.mark.parametrize("mode, what", [
    ("resolve_config:none", "returned a NoneType, not the run's RunConfig"),
    ("resolve_config:dict", "returned a dict, not the run's RunConfig"),
    ("initial_pose:short", "returned a pose of shape (2,), not a finite (x, y, theta) of shape (3,) from "
                           "initial_pose()"),
    ("initial_pose:nan", "not finite, not a finite (x, y, theta) of shape (3,) from initial_pose()"),
    ("initial_pose:text", "from initial_pose()"),
    ("initial_pose:raise", "failed in initial_pose: ValueError: no pose"),
    ("landmarks:triples", "returned true landmarks of shape (4, 4), not (L, 2) or (L, 3) finite positions or None from "
                          "landmarks()"),
    ("landmarks:nan", "with NaN or infinite positions, not (L, 2) or (L, 3) finite positions or None from landmarks()"),
    ("landmarks:inf", "with NaN or infinite positions"),
    ("landmark_ids:frac", "from landmark_ids()"),
    ("landmark_ids:short", "from landmark_ids()"),
    ("landmark_ids:negative", "from landmark_ids()"),
    ("reference:array", "not a pair (t (N,), xy (N, 2)) or None from reference()"),
    ("reference:shape", "a reference of t (3,) and xy (3, 3) (or not finite)"),
    ("reference:nan", "(or not finite), not a finite pair (t (N,), xy (N, 2)) from reference()"),
    ("length:negative", "returned -3 (int), not a whole number >= 0 or None from length()"),
    ("length:text", "returned 'five' (str), not a whole number >= 0 or None from length()"),
    ("length:bool", "returned True (bool)"),
    ("length:float", "returned 4.0 (float)"),
    ("length:raise", "failed in length: ZeroDivisionError: no length"),
])
def test_every_source_hook_is_checked_and_a_failure_before_the_first_step_finishes_the_outputs(hooks, tmp_path,
                                                                                             mode, what):
    """Every source hook's return is checked at the boundary (`slamcore.boundary.source_call`) against the Source
    contract, one line naming the source and the hook (exit 1), never an "unexpected AttributeError". A hook that
    fails before the first step stops the run there with its outputs finished: 0 steps, summary.json holding the
    error, a whole run.mcap."""
    out = tmp_path / "o"
    code, stdout, stderr = invoke(run_args(out, "source.kind=hooks_src", f"source.mode={mode}"))
    line = one_error(stderr)
    assert code == 1 and line.startswith(f"slamcore: error: {HOOKS_SRC} ") and what in line, line
    assert "unexpected" not in line and "this is a bug" not in line
    summary = finished(out, steps=0)
    assert what in summary["error"]


@pytest.mark.parametrize("mode", ["initial_pose:nan", "landmarks:triples", "landmarks:nan", "landmark_ids:frac",
                                  "reference:shape", "resolve_config:none"])
def test_source_hooks_are_checked_through_bench_and_import_too(hooks, tmp_path, mode):
    """The same rule through the doors without sinks: `bench` (its end-of-run hooks are the evaluator's:
    landmarks and reference read into the summary) and `slamcore import` (the log's metadata), one line naming the
    source and the hook, exit 1, no file left."""
    hook = mode.partition(":")[0]
    code, _, stderr = invoke(["bench", "--backends", "numpy", "--particles", "16", "--steps", "3", "--repeats", "1",
                              "--set", "source.kind=hooks_src", "--set", f"source.mode={mode}"])
    line = one_error(stderr)
    assert code == 1 and HOOKS_SRC in line and f"{hook}()" in line, line
    mcap = tmp_path / "i.mcap"
    (tmp_path / "data").mkdir()
    code, _, stderr = invoke(["import", "hooks_src", str(tmp_path / "data"), "-o", str(mcap), "--set",
                              f"source.mode={mode}",
                              "--set", "source.steps=4"])
    line = one_error(stderr)
    assert code == 1 and HOOKS_SRC in line and f"{hook}()" in line, line
    assert not any(p.name.startswith("i.mcap") for p in tmp_path.iterdir())


@pytest.mark.parametrize("mode, what", [
    ("text", "returned a time that is not a number ('0.3') at step 2"),
    ("bool", "returned a time that is not a number (True) at step 2"),
    ("array", "returned a time that is not a number (array("),
    ("inf", "returned a time that is not finite (inf)"),
    ("huge", "returned a time of 1e+300 s, beyond +-9e+09 s (a log stores times as int64 nanoseconds)"),
    ("beyond", "returned a time of 1e+10 s, beyond +-9e+09 s")])
def test_a_steps_time_is_a_real_number_a_log_can_store(hooks, tmp_path, mode, what):
    """`t` must be a real number (not a string, a bool or an array), finite and within +-MAX_TIME_S (the log
    stores int64 nanoseconds): refused at the boundary naming the source and the step, in a run (never blamed on
    the mcap sink, never accepted with exit 0) and in an import."""
    from slamcore.boundary import MAX_TIME_S

    assert MAX_TIME_S * 1e9 < 2**63 and MAX_TIME_S > 2e9  # Unix times of today fit
    out = tmp_path / "o"
    code, _, stderr = invoke(run_args(out, "source.kind=hooks_src", f"source.mode=t:{mode}"))
    line = one_error(stderr)
    assert code == 1 and line.startswith(f"slamcore: error: {HOOKS_SRC} {what}") and "at step 2" in line, line
    assert "sink" not in line
    finished(out, steps=2)
    mcap = tmp_path / "i.mcap"
    (tmp_path / "data").mkdir()
    code, _, stderr = invoke(["import", "hooks_src", str(tmp_path / "data"), "-o", str(mcap), "--set",
                              f"source.mode=t:{mode}",
                              "--set", "source.steps=4"])
    assert code == 1 and what in one_error(stderr)
    assert not any(p.name.startswith("i.mcap") for p in tmp_path.iterdir())


def _png_declaring(path: Path, width: int, height: int) -> None:
    """A PNG whose header declares width x height pixels (and holds a few bytes of data)."""
    import struct
    import zlib

    def chunk(kind: bytes, data: bytes) -> bytes:
        return struct.pack(">I", len(data)) + kind + data + struct.pack(">I", zlib.crc32(kind + data) & 0xFFFFFFFF)

    path.write_bytes(b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", struct.pack(">IIBBBBB", width, height, 8, 0, 0, 0, 0))
                     + chunk(b"IDAT", zlib.compress(b"\x00" * 100)) + chunk(b"IEND", b""))


def test_an_image_opencv_refuses_is_a_dataset_file_that_cannot_be_read(tmp_path):
    """OpenCV's refusal (cv2.error: more pixels than CV_IO_MAX_IMAGE_PIXELS) and its silent None (bytes that are no
    image) are one line naming the file (ConfigError, exit 2) from the one image reader, never a plugin's
    failure."""
    from slamcore.errors import ConfigError
    from slamcore.inputs import read_grey_image

    big, junk = tmp_path / "big.png", tmp_path / "junk.png"
    _png_declaring(big, 100000, 100000)
    junk.write_bytes(b"not an image at all")
    with pytest.raises(ConfigError) as exc:
        read_grey_image(big)
    assert str(exc.value).startswith(f"{big}: not a readable image (") and "CV_IO_MAX_IMAGE_PIXELS" in str(exc.value)
    assert "/io/opencv" not in str(exc.value)
    with pytest.raises(ConfigError, match="junk.png: not a readable image"):
        read_grey_image(junk)


@pytest.mark.parametrize("frame", [0, 1])
def test_a_kitti_frame_opencv_refuses_is_exit_2_naming_the_file(tmp_path, frame):
    """Through `run` on KITTI: the first frame (read for the image size, in resolve_config) and a later one (in
    steps) declaring 100000 x 100000 pixels are exit 2 naming the file, the dataset's bytes otherwise untouched."""
    import shutil

    from conftest import DATA, need

    seq = need(Path(DATA or "/nonexistent") / "kitti-odometry-snippets" / "seq06_frames000-050")
    ds = tmp_path / "ds"
    shutil.copytree(seq, ds)
    name = sorted((ds / "image_0").iterdir())[frame]
    _png_declaring(name, 100000, 100000)
    out = tmp_path / "o"
    code, _, stderr = invoke(["run", str(ROOT / "configs" / "kitti.yaml"), "--set", f"source.path={ds}", "--set",
                              "steps=3", "--set", "output.sinks.plot=false", "--out", str(out)])
    line = one_error(stderr)
    assert code == 2 and f"{name}: not a readable image (" in line and "CV_IO_MAX_IMAGE_PIXELS" in line, line
    assert "fix the plugin" not in line


@pytest.mark.parametrize("backend, mode, what", [
    ("hooks_fb5", "neff_negative", "returned neff=-5.0 from FB5 at step 1 (t=0.200), outside [0, 16]"),
    ("hooks_fb5", "neff_beyond", "returned neff=17.0 from FB5 at step 1 (t=0.200), outside [0, 16]"),
    ("hooks_fb5", "ancestors", "wrote field 'ancestor' in FB5 with 16 indices outside 0 .. 15 (such as 21)"),
    ("hooks_fb5_dev", "ancestors", "wrote field 'ancestor' in download of 'ancestor' with 16 indices outside 0 .. 15"),
])
def test_fb5s_neff_and_ancestors_are_held_to_their_range(hooks, tmp_path, monkeypatch, backend, mode, what):
    """N_eff of M normalised weights lies in [0, M] (a rounding's worth beyond is allowed), and each ancestor is a
    particle, 0 .. M - 1: a backend's FB5 handing back others is one line naming it, the block and the step, exit 1,
    through `run` (its outputs finished; the host-resident one's ancestors written in place, the device's when
    they are downloaded for the best path) and `bench`; not a silently wrong answer with exit 0."""
    monkeypatch.setenv("BOUNDARY_FB5", mode)
    out = tmp_path / "o"
    code, _, stderr = invoke(run_args(out, f"backends.FB5={backend}", "filter.particles=16", "output.best_path=true"))
    line = one_error(stderr)
    assert code == 1 and f"backend '{backend}' (class boundary_hooks." in line and what in line, line
    finished(out, steps=1)
    code, _, stderr = invoke(["bench", "--backends", backend, "--particles", "16", "--steps", "3", "--repeats", "1",
                              "--set", "output.best_path=true"])
    assert code == 1 and what.split(" at step")[0].split(" (such")[0] in one_error(stderr)


def test_an_neff_of_m_by_a_rounding_is_accepted(hooks, tmp_path, monkeypatch):
    """The bound leaves a float32's rounding of M (M x (1 + 1e-7)): a conforming device backend runs."""
    monkeypatch.setenv("BOUNDARY_FB5", "neff_rounded")
    code, _, stderr = invoke(run_args(tmp_path / "o", "backends.FB5=hooks_fb5", "filter.particles=16"))
    assert code == 0, stderr


def test_ctrl_c_in_a_plugins_availability_waits_for_it_to_return():
    """A plugin's `availability()` imports native modules (pyopencl's extension: its initialisation cannot take an
    exception half way, and nanobind printed a traceback of its own when Ctrl-C came there): a SIGINT during it is
    held, the call runs to its end, and the interrupt comes after, as KeyboardInterrupt."""
    import signal

    from slamcore import Availability
    from slamcore.boundary import availability

    ran = []

    class Importing:
        @classmethod
        def availability(cls):
            signal.raise_signal(signal.SIGINT)
            ran.append("the rest of the import")
            return Availability(True, "")

    with pytest.raises(KeyboardInterrupt):
        availability(Importing)
    assert ran == ["the rest of the import"]
    assert signal.getsignal(signal.SIGINT) is signal.default_int_handler  # put back
