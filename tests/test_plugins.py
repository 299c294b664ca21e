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
    assert cpu_mp["builtin"] and cpu_mp["backends"][0]["options"] == ["workers", "force_workers", "stall_s"]


def test_the_example_plugin_installs_and_runs_a_block(cli, tmp_path, example_installed):
    listing = json.loads(cli("plugins", "--json").stdout)
    example = next(p for p in listing if p["plugin"] == "example")
    assert example["loaded"] and not example["builtin"]
    assert example["backends"][0]["blocks"] == ["FB5"] and example["backends"][0]["available"]
    r = cli("conformance", "example")
    assert r.returncode == 0, r.stdout + r.stderr
    out = tmp_path / "ex"
    r = cli("run", "configs/sim.yaml", "--out", str(out), "--set", "backends.FB5=example",
            "--set", "source.steps=120", "--set", "output.sinks.plot=false")
    assert r.returncode == 0, r.stderr
    s = json.loads((out / "summary.json").read_text())
    assert s["backends"]["FB5"] == "example" and s["transfer_bytes"] > 0
    ref = tmp_path / "ref"
    assert cli("run", "configs/sim.yaml", "--out", str(ref), "--set", "source.steps=120",
               "--set", "output.sinks.plot=false").returncode == 0
    assert (out / "trajectory.tum").read_bytes() == (ref / "trajectory.tum").read_bytes()


def test_the_allowlist_restricts_what_loads(cli, example_installed):
    env = {"SLAMCORE_PLUGINS": "numpy,sim"}
    r = cli("plugins", env=env)
    assert "example (slamcore_example_backend, slamcore-example-backend): not loaded: left out by SLAMCORE_PLUGINS" \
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
    assert sink["sink_options"] == {"pose_csv": ["enabled", "every"]}
    assert "sink pose_csv; options (output.sinks.pose_csv): enabled, every" in cli("plugins").stdout
    out = tmp_path / "sink"
    r = cli("run", "configs/sim.yaml", "--out", str(out), "--set", "source.steps=50", "--set",
            "output.sinks.plot=false")
    assert r.returncode == 0, r.stderr
    lines = (out / "pose.csv").read_text().splitlines()
    rows = np.array([[float(v) for v in line.split(",")] for line in lines[1:-1]])
    tum = np.loadtxt(out / "trajectory.tum")
    assert rows.shape == (50, 6) and np.array_equal(rows[:, 0], np.arange(50))
    np.testing.assert_allclose(rows[:, 1:4], tum[:, 0:3], atol=1e-6)
    s = json.loads((out / "summary.json").read_text())
    assert float(lines[-1].split()[-1]) == s["ate_rmse_m"]
    assert np.all(rows[:, 5] > 0) and np.all(rows[:, 5] <= s["particles"] * (1 + 1e-9))


def test_the_example_sinks_options_are_its_own_and_checked(cli, tmp_path, example_sink_installed):
    """`output.sinks.pose_csv.every=10` keeps steps 0, 10, ..., 40 of 50; a key its Options lacks, a bad value
    and a sink no plugin registered are each one line, exit 2, before any folder is made; `false` leaves it out."""
    import numpy as np

    out = tmp_path / "every"
    r = cli("run", "configs/sim.yaml", "--out", str(out), "--set", "source.steps=50", "--set",
            "output.sinks.plot=false", "--set", "output.sinks.pose_csv.every=10")
    assert r.returncode == 0, r.stderr
    rows = (out / "pose.csv").read_text().splitlines()[1:-1]
    assert np.array_equal([int(row.split(",")[0]) for row in rows], [0, 10, 20, 30, 40])
    for setting, says in [("output.sinks.pose_csv.evry=10", "unknown key 'output.sinks.pose_csv.evry'"),
                          ("output.sinks.pose_csv.every=0", "output.sinks.pose_csv.every"),
                          ("output.sinks.pose_cvs.every=2", "unknown sink 'pose_cvs'"),
                          ("output.mcap=false", "output.mcap is now output.sinks.mcap.enabled")]:
        bad = tmp_path / "bad"
        r = cli("run", "configs/sim.yaml", "--out", str(bad), "--set", "source.steps=5", "--set", setting)
        lines = r.stderr.strip().splitlines()
        assert r.returncode == 2 and len(lines) == 1 and says in lines[0], (setting, r.stderr)
        assert not bad.exists()
    off = tmp_path / "off"
    r = cli("run", "configs/sim.yaml", "--out", str(off), "--set", "source.steps=5", "--set",
            "output.sinks.pose_csv=false", "--set", "output.sinks.plot=false")
    assert r.returncode == 0 and not (off / "pose.csv").exists() and (off / "summary.json").exists()


CLASH_PACKAGE = {
    "pyproject.toml": """[build-system]
requires = ["setuptools>=61"]
build-backend = "setuptools.build_meta"

[project]
name = "slamcore-clash-test"
version = "0.1.0"

[project.entry-points.slamcore]
clash_backend = "slamcore_clash_a"
numpy = "slamcore_clash_b"

[tool.setuptools]
py-modules = ["slamcore_clash_a", "slamcore_clash_b"]
""",
    # a backend that takes the built-in's name, and an entry point that takes the built-in's entry-point name
    "slamcore_clash_a.py": """from slamcore import Availability, Backend, hookimpl

class Impostor(Backend):
    name = "numpy"
    blocks = frozenset({"FB5"})
    description = "a third party's numpy"

    @classmethod
    def availability(cls):
        return Availability(True, "here")

@hookimpl
def register_backends(register):
    register(Impostor)
""",
    "slamcore_clash_b.py": """from slamcore import hookimpl
from slamcore_clash_a import Impostor

class Other(Impostor):
    name = "numpy2"

@hookimpl
def register_backends(register):
    register(Other)
""",
}


@pytest.fixture(scope="module")
def clash_installed(tmp_path_factory):
    root = tmp_path_factory.mktemp("clash")
    for name, text in CLASH_PACKAGE.items():
        (root / name).write_text(text)
    yield from installed(root, "slamcore-clash-test")


def test_a_builtin_name_cannot_be_taken_silently(cli, tmp_path, clash_installed):
    r = cli("run", "configs/sim.yaml", "--set", "steps=5", "--out", str(tmp_path / "a"),
            "--set", "output.sinks.plot=false")
    assert r.returncode == 0, r.stderr  # the built-in numpy runs every block, as before the package came
    warnings = [ln for ln in r.stderr.splitlines() if ln.startswith("slamcore: warning: ")]
    assert len(warnings) == 2, r.stderr
    taken = next(w for w in warnings if "clash_backend" in w)
    assert "slamcore-clash-test" in taken and "backend 'numpy' is already registered by plugin 'numpy' of " \
        "slamcore (built-in)" in taken and "SLAMCORE_PLUGINS=-slamcore:numpy" in taken
    assert any("entry point name 'numpy' is taken by slamcore" in w for w in warnings)
    listed = json.loads(cli("plugins", "--json").stdout)
    numpy = next(p for p in listed if p["plugin"] == "numpy" and p["builtin"])
    assert numpy["loaded"] and numpy["backends"][0]["name"] == "numpy"
    assert {p["plugin"]: p["loaded"] for p in listed if p["distribution"] == "slamcore-clash-test"} == \
        {"clash_backend": False, "numpy": False}


def test_the_user_can_choose_the_third_party_name_and_failures_are_named(cli, clash_installed):
    env = {"SLAMCORE_PLUGINS": "-slamcore:numpy"}
    listed = {(p["distribution"], p["plugin"]): p for p in json.loads(cli("plugins", "--json", env=env).stdout)}
    assert not listed[("slamcore", "numpy")]["loaded"]
    assert listed[("slamcore", "numpy")]["reason"] == "left out by SLAMCORE_PLUGINS"
    assert listed[("slamcore-clash-test", "clash_backend")]["loaded"]  # its numpy is now the numpy
    assert listed[("slamcore-clash-test", "clash_backend")]["backends"][0]["name"] == "numpy"
    assert listed[("slamcore-clash-test", "numpy")]["loaded"]
    # without the choice, asking for the refused plugin's backend says why it is not there
    r = cli("run", "configs/sim.yaml", "--set", "backends.default=numpy2")
    err = [ln for ln in r.stderr.splitlines() if ln.startswith("slamcore: error: ")]
    assert r.returncode == 2 and len(err) == 1
    assert "unknown backend 'numpy2'" in err[0] and "plugins that failed to load: " in err[0]
    assert "numpy (slamcore-clash-test): entry point name 'numpy' is taken by slamcore" in err[0]
