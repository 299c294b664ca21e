"""Issue 27, rule 3 (configs): a value that validates must not give a wrong answer, and rules 5 and 6 for two
commands (a SIGHUP to a sweep's or a cpu_mp run's process group; bench records with any number not finite).

Each rule is tried through more than one door: `--set`, a config file, `replay --set`, `bench --set`, and the
config models themselves. The truth each test holds to is independent of the code under test: the exit code, the
words of the one line, and that no output was written.
"""

from __future__ import annotations

import json
import math
import os
import re
import signal
import subprocess
import sys
from pathlib import Path
from typing import Any

import pytest
from fuzz import invoke, wait_for_steps
from pydantic import BaseModel, ValidationError

from conftest import ROOT, dataset, need

SIM = str(ROOT / "configs" / "sim.yaml")
TINY = ["--set", "steps=3", "--set", "output.sinks.plot=false", "--no-progress"]


def _one_line(code: int | None, err: str) -> str:
    lines = [ln for ln in err.splitlines() if ln.strip() and not ln.startswith("slamcore: warning:")]
    assert "Traceback" not in err, err
    assert len(lines) == 1, err
    return lines[0]


def _refused(argv: list[str], *words: str, out: Path | None = None) -> str:
    """`slamcore ARGV` ends with exit 2 and one line holding every word; no output folder (or .partial) made."""
    code, err = invoke(argv)
    line = _one_line(code, err)
    assert code == 2, err
    for w in words:
        assert w in line, line
    if out is not None:
        assert not out.exists() and not out.with_name(out.name + ".partial").exists()
    return line


def _config(tmp_path: Path, text: str, name: str = "c.yaml") -> str:
    p = tmp_path / name
    p.write_text(text)
    return str(p)


# --- Every standard deviation is 0 or more (`slamcore.schema.Std`), above 0 where it is inverted ---------------

def _config_models() -> list[tuple[str, type[BaseModel]]]:
    """Every config model a user's keys reach: the run's sections, the motion and measurement models, and the
    options of every registered backend, source, sensor and extractor."""
    from slamcore import config as c
    from slamcore.plugins import get_registry

    reg = get_registry()
    models: list[tuple[str, type[BaseModel]]] = [
        ("filter", c.FilterConfig), ("filter.association", c.AssociationConfig), ("output", c.OutputConfig)]
    models += [(role, cls) for (role, _), cls in reg.models.items()]
    models += [(f"backends.options.{n}", cls.Options) for n, cls in reg.backends.items()]
    models += [(f"source[{k}]", cls.Options) for k, cls in reg.sources.items()]
    models += [(f"sensor[{k}]", cls.Options) for k, cls in reg.sensors.items()]
    models += [(f"extractor[{k}]", cls.Options) for k, cls in reg.extractors.items()]
    return models


NOISE = re.compile(r"sigma|noise|std|var")


def _noise_fields() -> list[tuple[str, type[BaseModel], str]]:
    return [(where, model, name) for where, model in _config_models() for name in model.model_fields
            if NOISE.search(name) and name not in ("search_sigma",)]  # (search_sigma: a gate in sigmas, > 0)


def _with(model: type[BaseModel], name: str, value: float) -> dict[str, Any]:
    """A valid mapping for `model` (its required strings filled in) with field `name` set to `value` (every
    element, for a tuple)."""
    data: dict[str, Any] = {n: "x" for n, f in model.model_fields.items() if f.is_required()}
    default = model.model_fields[name].get_default(call_default_factory=True)
    data[name] = [value] * len(default) if isinstance(default, tuple | list) else value
    return data


def test_every_noise_field_of_every_config_model_is_found():
    """The rule below is only as good as the fields it finds: these are the ones that exist today."""
    found = {f"{w}.{n}" for w, _, n in _noise_fields()}
    for key in ("motion.noise_abs", "motion.noise_rel", "measurement.sigma_range", "measurement.sigma_bearing_deg",
                "measurement.sigma_px", "measurement.sigma_rho", "source[kitti].scale_noise",
                "source[kitti].heading_noise_deg"):
        assert key in found, found


@pytest.mark.parametrize(("where", "model", "name"), _noise_fields(),
                         ids=[f"{w}.{n}" for w, _, n in _noise_fields()])
def test_no_config_model_takes_a_negative_standard_deviation(where, model, name):
    """Every std, variance or noise of every config model: negative is refused (its square would be a positive
    variance: noise_abs [-1, -1] ran as [1, 1] with exit 0), and the line says what a std is."""
    with pytest.raises(ValidationError) as exc:
        model.model_validate(_with(model, name, -1.0))
    assert "cannot be negative" in str(exc.value) or "must be above 0" in str(exc.value), str(exc.value)
    model.model_validate(_with(model, name, 0.01))  # a small positive std is a std


@pytest.mark.parametrize(("key", "value", "words"), [
    ("motion.noise_abs", "[-1,-1]", ["motion.noise_abs.0", "cannot be negative"]),
    ("motion.noise_rel", "[-0.5,-0.5]", ["motion.noise_rel.0", "cannot be negative"]),
    ("motion.noise_abs", "[0.001,-1e-9]", ["motion.noise_abs.1", "cannot be negative"]),
    ("measurement.sigma_range", "0", ["measurement.sigma_range", "above 0"]),
    ("measurement.sigma_range", "-0.1", ["measurement.sigma_range", "above 0"]),
    ("measurement.sigma_bearing_deg", "-1", ["measurement.sigma_bearing_deg", "above 0"]),
])
def test_a_negative_or_zero_noise_is_refused_before_the_run(tmp_path, key, value, words):
    out = tmp_path / "o"
    _refused(["run", SIM, "-o", str(out), "--set", f"{key}={value}", *TINY], *words, out=out)


def test_the_std_rule_holds_through_a_file_a_replay_a_bench_and_the_camera(tmp_path):
    # a config file (not --set), another motion model
    cfg = _config(tmp_path, "motion: {model: unicycle, noise_rel: [0.1, -0.2]}\n")
    _refused(["run", cfg, *TINY], "motion.noise_rel.1", "cannot be negative")
    # the camera's pixel noise and inverse-depth prior, both inverted
    cfg = _config(tmp_path, "measurement: {model: camera, sigma_px: 0}\n", "cam.yaml")
    _refused(["run", cfg, *TINY], "measurement.sigma_px", "above 0")
    _refused(["run", str(ROOT / "configs" / "sim_camera_points.yaml"), "--set", "measurement.sigma_rho=-0.1",
              *TINY], "measurement.sigma_rho", "above 0")
    # a source's own made-up noise (the options are checked before the dataset is read)
    _refused(["run", SIM, "--set", "source.kind=kitti", "--set", "source.path=/nonexistent", "--set",
              "source.scale_noise=-0.03", *TINY], "source.scale_noise", "cannot be negative")
    # bench and replay take --set the same way
    _refused(["bench", "--config", SIM, "--particles", "16", "--steps", "2", "--repeats", "1", "--set",
              "motion.noise_abs=[-1,-1]"], "motion.noise_abs.0", "cannot be negative")
    log = tmp_path / "L"
    code, err = invoke(["run", SIM, "-o", str(log), *TINY])
    assert code == 0, err
    out = tmp_path / "r"
    _refused(["replay", str(log / "run.mcap"), "-o", str(out), "--set", "motion.noise_rel=[-0.5,-0.5]",
              "--no-progress"], "motion.noise_rel.0", "cannot be negative", out=out)


def test_a_zero_noise_is_no_noise_and_runs(tmp_path):
    """0 is a std (noise-free odometry), not an error: only negative ones are refused."""
    code, err = invoke(["run", SIM, "--set", "motion.noise_abs=[0,0]", "--set", "motion.noise_rel=[0,0]", *TINY])
    assert code == 0, err


# --- An angular std beyond what a linearised update can mean (45 degrees) ---------------------------------------

@pytest.mark.parametrize("value", ["359", "1e9", "45.01", "90"])
def test_a_bearing_noise_beyond_45_degrees_is_refused_up_front(tmp_path, value):
    """1e9 deg used to pass the config check, and 359 deg ran to exit 0 with a map error of 11.6 m."""
    out = tmp_path / "o"
    _refused(["run", SIM, "-o", str(out), "--set", f"measurement.sigma_bearing_deg={value}", *TINY],
             "measurement.sigma_bearing_deg", "45 deg", "linearised (EKF)", out=out)


def test_the_angle_bound_holds_for_every_angle_noise_and_door(tmp_path):
    code, err = invoke(["run", SIM, "--set", "measurement.sigma_bearing_deg=45", *TINY])  # the bound itself
    assert code == 0, err
    cfg = _config(tmp_path, "measurement: {model: range_bearing, sigma_bearing_deg: 180}\n")
    _refused(["run", cfg, *TINY], "measurement.sigma_bearing_deg", "at most 45")
    _refused(["run", SIM, "--set", "source.kind=kitti", "--set", "source.path=/nonexistent", "--set",
              "source.heading_noise_deg=90", *TINY], "source.heading_noise_deg", "at most 45")
    log = tmp_path / "L"
    code, err = invoke(["run", SIM, "-o", str(log), *TINY])
    assert code == 0, err
    _refused(["replay", str(log / "run.mcap"), "-o", str(tmp_path / "r"), "--set",
              "measurement.sigma_bearing_deg=359", "--no-progress"], "measurement.sigma_bearing_deg", "at most 45")
    _refused(["bench", "--config", SIM, "--particles", "16", "--steps", "2", "--repeats", "1", "--set",
              "measurement.sigma_bearing_deg=359"], "measurement.sigma_bearing_deg", "at most 45")


# --- A calibration scale is above 0, in every motion model ------------------------------------------------------

@pytest.mark.parametrize("model", ["diff_drive", "unicycle", "ackermann"])
@pytest.mark.parametrize("scale", ["[0, 0]", "[1, 0]", "[-1, 1]"])
def test_a_calibration_scale_is_above_zero_in_every_motion_model(tmp_path, model, scale):
    """scale [0, 0] used to end at step 0 as "NaN or infinite odometry; clean the input" (exit 1): it is a config
    error, named as one."""
    out = tmp_path / "o"
    cfg = _config(tmp_path, f"motion: {{model: {model}, scale: {scale}}}\n")
    _refused(["run", cfg, "-o", str(out), *TINY], "motion.scale.", "calibration scale", "above 0", out=out)


def test_the_scale_rule_through_set_and_replay(tmp_path):
    _refused(["run", SIM, "--set", "motion.scale=[0,0]", *TINY], "motion.scale.0", "above 0")
    log = tmp_path / "L"
    code, err = invoke(["run", SIM, "-o", str(log), *TINY])
    assert code == 0, err
    _refused(["replay", str(log / "run.mcap"), "-o", str(tmp_path / "r"), "--set", "motion.scale=[1,-1]",
              "--no-progress"], "motion.scale.1", "above 0")
    code, err = invoke(["run", SIM, "--set", "motion.scale=[1.02,0.98]", *TINY])  # a real calibration runs
    assert code == 0, err


# --- Known association needs ids: refused before the run where the observations have none -----------------------

def test_known_association_with_hidden_ids_is_refused_before_the_first_step(tmp_path):
    """hide_ids with known association used to fail at step 0 (exit 1) with an output folder; it is a mismatch of
    two keys, refused up front (exit 2) naming both, nothing written."""
    out = tmp_path / "o"
    _refused(["run", SIM, "-o", str(out), "--set", "source.hide_ids=true", "--set",
              "filter.association.method=known", *TINY],
             "filter.association.method: known", "source.hide_ids: true", "ml", out=out)
    code, err = invoke(["run", SIM, "--set", "source.hide_ids=true", "--set", "filter.association.method=ml",
                        *TINY])
    assert code == 0, err  # the same source with maximum likelihood runs


def test_known_association_without_ids_through_replay_bench_and_the_session(tmp_path):
    log = tmp_path / "L"
    code, err = invoke(["run", SIM, "-o", str(log), "--set", "source.hide_ids=true", "--set",
                        "filter.association.method=ml", *TINY])
    assert code == 0, err
    out = tmp_path / "r"
    # a log recorded without ids: its steps have none, whatever the replay's config says
    _refused(["replay", str(log / "run.mcap"), "-o", str(out), "--set", "filter.association.method=known",
              "--no-progress"], "filter.association.method: known", "source.kind: mcap", out=out)
    code, err = invoke(["replay", str(log / "run.mcap"), "-o", str(out), "--no-progress"])
    assert code == 0, err  # recorded with ml, replayed with ml
    _refused(["bench", "--config", SIM, "--particles", "16", "--steps", "2", "--repeats", "1", "--set",
              "source.hide_ids=true"], "filter.association.method: known", "source.hide_ids")

    from slamcore.config import load_config
    from slamcore.errors import ConfigError
    from slamcore.session import Session

    with pytest.raises(ConfigError, match="needs landmark ids"):  # every door builds its run here
        Session(load_config(SIM, ["source.hide_ids=true", "filter.association.method=known"]))


def test_known_association_on_a_source_or_sensor_without_ids_is_refused(tmp_path):
    """Sources with no ids at all (the vehicle logs, CARMEN scans through the laser sensor) say so before the
    first step, for every config that asks them for known association."""
    need(dataset("victoria-park"))
    _refused(["run", str(ROOT / "configs" / "victoria_park.yaml"), "--set", "filter.association.method=known",
              *TINY], "filter.association.method: known", "source.kind: victoria_park")
    need(dataset("radish-raw", "aces.clf.bz2"))
    _refused(["run", str(ROOT / "configs" / "aces.yaml"), "--set", "filter.association.method=known", *TINY],
             "filter.association.method: known", "sensor.kind: laser")


def test_sources_and_sensors_say_whether_they_carry_ids():
    from slamcore.plugins import get_registry

    reg = get_registry()
    assert reg.sensors["laser"].gives_ids is False and reg.sensors["camera"].gives_ids is True


# --- bench --from-json: every number of a record is finite ------------------------------------------------------

def _records(tmp_path: Path) -> tuple[Path, list[dict]]:
    path = tmp_path / "r0.json"
    code, err = invoke(["bench", "--particles", "16", "--steps", "2", "--repeats", "1", "--json", str(path)])
    assert code == 0, err
    return path, json.loads(path.read_text())


@pytest.mark.parametrize("bad", ["NaN", "Infinity", "-Infinity"])
def test_bench_records_with_any_number_not_finite_are_one_line(tmp_path, bad):
    """Real records with their numbers made NaN used to give "unexpected ValueError: cannot convert float NaN to
    integer" (exit 1); every numeric field, not only the median, is checked: one line naming it, exit 2, no
    figure written."""
    _, recs = _records(tmp_path)
    numeric = [k for k, v in recs[0].items() if isinstance(v, int | float) and not isinstance(v, bool)]
    assert {"particles", "steps", "median_ms"} <= set(numeric)
    for key in numeric:
        text = json.dumps(recs, indent=1)
        edited = tmp_path / f"{key}.json"
        # the one field of the last record, written as Python's json writes a non-finite float
        i = text.rindex(f'"{key}": ')
        j = i + len(f'"{key}": ')
        end = min(k for k in (text.find(",", j), text.find("\n", j)) if k >= 0)
        edited.write_text(text[:j] + bad + text[end:])
        png = tmp_path / f"{key}.png"
        line = _refused(["bench", "--from-json", str(edited), "--plot", str(png)], f"record {len(recs)}",
                        repr(key), "not a finite number")
        assert not png.exists(), line
    every = re.sub(r'(": )(-?[0-9][0-9.e+-]*)', r"\1" + bad, json.dumps(recs))  # the newcomer's edit
    p = tmp_path / "all.json"
    p.write_text(every)
    _refused(["bench", "--from-json", str(p), "--plot", str(tmp_path / "p.png")], "not a finite number")
    _refused(["bench", "--from-json", str(p)], "not a finite number")  # the table, without a figure


def test_a_summary_with_a_non_finite_number_anywhere_is_one_line(tmp_path):
    """The same reader rule for a run's summary.json (`plot`): a NaN in a field that no figure draws, or nested
    in the block times, is refused as damage (slamcore writes null there)."""
    run = tmp_path / "run"
    code, err = invoke(["run", SIM, "-o", str(run), "--set", "steps=3", "--no-progress"])
    assert code == 0, err
    summary = json.loads((run / "summary.json").read_text())
    assert isinstance(summary.get("block_ms"), dict)
    for edit in ({"resamples": math.nan}, {"block_ms": {**summary["block_ms"], "FB1": math.inf}},
                 {"particles": math.nan}):
        (run / "summary.json").write_text(json.dumps({**summary, **edit}))
        for png in run.glob("*.png"):
            png.unlink()
        key = next(iter(edit)) if "block_ms" not in edit else "block_ms.FB1"
        _refused(["plot", str(run)], repr(key), "not a finite number")
        assert not list(run.glob("*.png"))


def test_the_readback_rule_itself():
    from slamcore.errors import ConfigError
    from slamcore.readback import check_numbers_finite

    check_numbers_finite({"a": [1, 2.5, {"b": 0}], "c": None, "d": "x", "e": True}, "w", "h")
    for bad, where in (({"a": [1, math.nan]}, "'a.1'"), ({"a": {"b": -math.inf}}, "'a.b'"), ([math.inf], "'0'")):
        with pytest.raises(ConfigError, match=re.escape(where)):
            check_numbers_finite(bad, "w", "h")


# --- A SIGHUP to the process group: one line, nothing from multiprocessing's resource tracker ------------------

def _hup_default() -> None:
    signal.signal(signal.SIGHUP, signal.SIG_DFL)


@pytest.mark.parametrize("door", ["sweep", "cpu_mp"])
def test_sighup_to_the_whole_process_group_is_one_line(tmp_path, door):
    """`set -m; timeout 55 slamcore sweep ... & kill -HUP $!`: timeout passes the signal to its whole group,
    multiprocessing's resource tracker among them, which ignores SIGINT and SIGTERM but died of SIGHUP: exit 130
    came with 23 lines of its warning and KeyError tracebacks. Now the tracker ignores SIGHUP too."""
    out = tmp_path / "out"
    cmd = [sys.executable, "-m", "slamcore.cli"]
    if door == "sweep":
        cmd += ["sweep", SIM, "--seeds", "1-2", "--jobs", "1", "-o", str(out), "--set", "source.steps=100000",
                "--set", "output.sinks.plot=false"]
        progress = out / "sim" / "seed-1"
    else:
        cmd += ["run", SIM, "-o", str(out), "--set", "source.steps=100000", "--set", "output.sinks.plot=false",
                "--set", "backends.default=cpu_mp", "--no-progress"]
        progress = out
    p = subprocess.Popen(cmd, cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                         start_new_session=True, preexec_fn=_hup_default)
    try:
        wait_for_steps(progress)
    finally:
        os.killpg(p.pid, signal.SIGHUP)  # the group: the command, its workers and the resource tracker
    stdout, err = p.communicate(timeout=90)
    assert p.returncode == 130, err
    assert "resource_tracker" not in err and "Traceback" not in err and "KeyError" not in err, err
    if door == "sweep":
        assert _one_line(p.returncode, err) == "slamcore: interrupted", err
    else:
        assert not err.strip() and "(interrupted)" in stdout, (stdout, err)


def test_the_resource_tracker_starts_with_sighup_ignored_and_the_handler_is_put_back():
    """The root of the fix, read from the kernel: the tracker's SIGHUP is ignored (or blocked), and the starting
    process keeps its own SIGHUP handler and mask."""
    code = """if True:
        import signal
        from multiprocessing import resource_tracker
        from slamcore.signals import start_resource_tracker
        def mine(*a): pass
        signal.signal(signal.SIGHUP, mine)
        start_resource_tracker()
        status = open(f"/proc/{resource_tracker._resource_tracker._pid}/status").read()
        fields = dict(ln.split(":", 1) for ln in status.splitlines() if ":" in ln)
        bit = 1 << (signal.SIGHUP - 1)
        ignored = int(fields["SigIgn"], 16) & bit or int(fields["SigBlk"], 16) & bit
        print(bool(ignored), signal.getsignal(signal.SIGHUP) is mine,
              signal.SIGHUP in signal.pthread_sigmask(signal.SIG_BLOCK, []))
    """
    r = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, timeout=60,
                       preexec_fn=_hup_default)
    assert r.returncode == 0, r.stderr
    assert r.stdout.split() == ["True", "True", "False"], r.stdout
