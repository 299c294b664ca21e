"""Plugins come through the entry-point group: a third-party package is installed, and it is there."""

import json
import subprocess
import sys

import pytest

from conftest import ROOT

EXAMPLE = ROOT / "docs" / "examples" / "slamcore-example-backend"


def pip(*args):
    return subprocess.run([sys.executable, "-m", "pip", "--disable-pip-version-check", "-q", *args],
                          capture_output=True, text=True, timeout=600)


def installed(package, distribution: str):
    """A package of docs/examples installed for a module's tests, and uninstalled after them."""
    r = pip("install", "--no-deps", "--no-build-isolation", str(package))
    assert r.returncode == 0, r.stderr
    yield
    pip("uninstall", "-y", distribution)


@pytest.fixture(scope="module")
def example_installed():
    yield from installed(EXAMPLE, "slamcore-example-backend")


def test_builtin_plugins_are_listed_with_their_blocks(cli):
    r = cli("plugins")
    assert r.returncode == 0
    assert "numpy (slamcore.reference.plugin, built-in): loaded" in r.stdout
    assert "backend numpy: blocks FB1, association, FB2, FB3, FB4, FB5; available" in r.stdout
    assert "source sim" in r.stdout
    assert "cpu_mp (slamcore_cpu_mp.backend, built-in): loaded" in r.stdout and "options: workers" in r.stdout
    cpu_mp = next(p for p in json.loads(cli("plugins", "--json").stdout) if p["plugin"] == "cpu_mp")
    assert cpu_mp["builtin"] and cpu_mp["backends"][0]["options"] == ["workers"]


def test_the_example_plugin_installs_and_runs_a_block(cli, tmp_path, example_installed):
    listing = json.loads(cli("plugins", "--json").stdout)
    example = next(p for p in listing if p["plugin"] == "example")
    assert example["loaded"] and not example["builtin"]
    assert example["backends"][0]["blocks"] == ["FB5"] and example["backends"][0]["available"]
    r = cli("conformance", "example")
    assert r.returncode == 0, r.stdout + r.stderr
    out = tmp_path / "ex"
    r = cli("run", "configs/sim.yaml", "--out", str(out), "--set", "backends.FB5=example",
            "--set", "source.steps=120", "--set", "output.plot=false")
    assert r.returncode == 0, r.stderr
    s = json.loads((out / "summary.json").read_text())
    assert s["backends"]["FB5"] == "example" and s["transfer_bytes"] > 0
    ref = tmp_path / "ref"
    assert cli("run", "configs/sim.yaml", "--out", str(ref), "--set", "source.steps=120",
               "--set", "output.plot=false").returncode == 0
    assert (out / "trajectory.tum").read_bytes() == (ref / "trajectory.tum").read_bytes()


def test_the_allowlist_restricts_what_loads(cli, example_installed):
    env = {"SLAMCORE_PLUGINS": "numpy,sim"}
    r = cli("plugins", env=env)
    assert "example (slamcore_example_backend, slamcore-example-backend): not loaded: not in SLAMCORE_PLUGINS" \
        in r.stdout
    r = cli("run", "configs/sim.yaml", "--set", "backends.FB5=example", env=env)
    assert r.returncode == 2 and "backends.FB5: unknown backend 'example'" in r.stderr


def test_a_block_the_backend_lacks_is_refused(cli, example_installed):
    r = cli("run", "configs/sim.yaml", "--set", "backends.FB2=example")
    assert r.returncode == 2
    assert "backend 'example' does not implement FB2 (it implements: FB5)" in r.stderr


def test_a_plugin_that_fails_to_import_is_reported_not_fatal(monkeypatch):
    import importlib.metadata

    from slamcore import plugins

    good = list(importlib.metadata.entry_points(group="slamcore"))
    broken = importlib.metadata.EntryPoint("broken", "slamcore_no_such_module", "slamcore")
    monkeypatch.setattr(plugins, "entry_points", lambda group: [*good, broken])
    reg = plugins.load_plugins()
    info = {p.name: p for p in reg.plugins}
    assert not info["broken"].loaded and "ModuleNotFoundError" in info["broken"].reason
    assert info["numpy"].loaded and "numpy" in reg.backends


SINK = ROOT / "docs" / "examples" / "slamcore-example-sink"


@pytest.fixture(scope="module")
def example_sink_installed():
    yield from installed(SINK, "slamcore-example-sink")


def test_the_example_sink_installs_and_writes_every_step(cli, tmp_path, example_sink_installed):
    """A third-party sink sees each step's mean pose: its CSV equals trajectory.tum's positions, and its last
    line carries the summary's ATE."""
    import numpy as np

    listing = json.loads(cli("plugins", "--json").stdout)
    sink = next(p for p in listing if p["plugin"] == "example_sink")
    assert sink["loaded"] and not sink["builtin"] and sink["sinks"] == ["pose_csv"]
    out = tmp_path / "sink"
    r = cli("run", "configs/sim.yaml", "--out", str(out), "--set", "source.steps=50", "--set", "output.plot=false")
    assert r.returncode == 0, r.stderr
    lines = (out / "pose.csv").read_text().splitlines()
    rows = np.array([[float(v) for v in line.split(",")] for line in lines[1:-1]])
    tum = np.loadtxt(out / "trajectory.tum")
    assert rows.shape == (50, 6) and np.array_equal(rows[:, 0], np.arange(50))
    np.testing.assert_allclose(rows[:, 1:4], tum[:, 0:3], atol=1e-6)
    s = json.loads((out / "summary.json").read_text())
    assert float(lines[-1].split()[-1]) == s["ate_rmse_m"]
    assert np.all(rows[:, 5] > 0) and np.all(rows[:, 5] <= s["particles"] * (1 + 1e-9))
