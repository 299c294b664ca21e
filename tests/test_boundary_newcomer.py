"""Issue 27, rule 9: the bugs a newcomer hit, each tried as a class through several doors.

- the map score under unknown association matches by position (one to one, gated), by id only under known
  association: the metric itself on hand-built maps with known answers, then `run`, `replay` and the well-seen
  figure;
- an output folder is never silently empty: `run` and `replay` with `--out` and no sink that writes files;
- every backend a block names is bound, and a backend lacking part of the contract is one line: `run`,
  `conformance`, a host-resident third party's;
- a recorded `source.path` is absolute: replay's config.yaml re-runs from another folder, `parse_config`;
- `--version` on every command.
"""

from __future__ import annotations

import contextlib
import importlib.metadata
import io
import itertools
import json
import sys
from pathlib import Path

import numpy as np
import pytest
import yaml
from fuzz import invoke

from slamcore.metrics import map_errors

ROOT = Path(__file__).resolve().parents[1]
SIM = str(ROOT / "configs" / "sim.yaml")
QUIET = ["--no-progress", "--set", "output.sinks.plot=false"]


def errors(stderr: str) -> list[str]:
    return [ln for ln in stderr.splitlines() if ln.strip() and not ln.startswith("slamcore: warning:")]


def summary(folder: Path) -> dict:
    return json.loads((folder / "summary.json").read_text())


# --- the map score ---------------------------------------------------------------------------------------------


def test_assignment_is_the_least_cost_one_to_one_matching():
    from slamcore.metrics import assignment

    rng = np.random.default_rng(27)
    for _ in range(150):
        n, m = int(rng.integers(1, 6)), int(rng.integers(1, 6))
        cost = rng.random((n, m)).round(2)
        got = assignment(cost)
        k = min(n, m)
        assert (got >= 0).sum() == k and len(set(got[got >= 0].tolist())) == k  # one to one, as many as can be
        best = min(sum(cost[r, c] for r, c in zip(rows, cols, strict=True))
                   for rows in itertools.combinations(range(n), k) for cols in itertools.permutations(range(m), k))
        assert sum(cost[i, got[i]] for i in range(n) if got[i] >= 0) == pytest.approx(best)


def test_match_by_position_is_one_to_one_gated_and_not_greedy():
    from slamcore.metrics import MAP_GATE_M, map_rmse, match_landmarks

    assert MAP_GATE_M == 2.0  # the gate docs/summary.md states
    truth = np.array([[0.0, 0.0], [1.5, 0.0], [10.0, 10.0]])  # X, Y, Z
    est = np.array([[0.4, 0.0], [-1.0, 0.0], [20.0, 20.0]])  # A (0.4 from X, 1.1 from Y), B (1.0 from X), D far
    i, j = match_landmarks(est, truth)
    # nearest-first would pair A with X and leave B without a partner; the least-cost matching is A-Y, B-X
    assert sorted(zip(i.tolist(), j.tolist(), strict=True)) == [(0, 1), (1, 0)]
    # the filter's own ids collide with the survey's (0, 1, 2): by position they are ignored
    rmse, n = map_rmse(np.array([0, 1, 2]), est, np.array([0, 1, 2]), truth, by_id=False)
    assert n == 2 and rmse == pytest.approx(np.sqrt((1.1**2 + 1.0**2) / 2))
    # by id (known association) they are the truth: D is scored against Z, however far
    rmse, n = map_rmse(np.array([0, 1, 2]), est, np.array([0, 1, 2]), truth, by_id=True)
    assert n == 3 and rmse == pytest.approx(np.sqrt((0.4**2 + 2.5**2 + 200) / 3))
    # a duplicate takes no truth twice: two estimates of Z (the only landmark within the gate), one matched
    i, j = match_landmarks(np.array([[10.1, 10.0], [10.0, 10.3]]), truth)
    assert i.tolist() == [0] and j.tolist() == [2]
    # a survey without ids is matched by position even under known association; nothing within the gate: none
    assert map_rmse(np.array([5]), np.array([[0.0, 0.3]]), None, truth, by_id=True) == (pytest.approx(0.3), 1)
    assert map_rmse(np.array([5]), np.array([[50.0, 50.0]]), None, truth)[1] == 0
    # the pairing can be made on other positions (the aligned map) while the error is of the map as given
    shifted = est[:2] + [5.0, 0.0]
    rmse, n = map_rmse(np.array([7, 8]), shifted, None, truth, match_at=est[:2])
    assert n == 2 and rmse == pytest.approx(np.sqrt(((5.4 - 1.5) ** 2 + 4.0**2) / 2))


def test_unknown_association_is_scored_like_known_through_run_replay_and_well_seen(tmp_path):
    steps = ["--set", "steps=300"]
    code, err = invoke(["run", SIM, "-o", str(tmp_path / "known"), *steps, *QUIET])
    assert code == 0, err
    code, err = invoke(["run", SIM, "-o", str(tmp_path / "ml"), *steps, *QUIET, "--set", "source.hide_ids=true",
                        "--set", "filter.association.method=ml"])
    assert code == 0, err
    known, ml = summary(tmp_path / "known"), summary(tmp_path / "ml")
    # before: "map RMSE 13 m over 10 landmarks" (the filter's ids matched to the simulator's)
    assert ml["map_landmarks"] >= 0.9 * known["map_landmarks"] and known["map_landmarks"] >= 30
    assert ml["map_rmse_m"] < 0.5 and ml["map_rmse_m"] == pytest.approx(known["map_rmse_m"], rel=0.5)
    assert ml["map_well_seen"] >= 0.9 * known["map_well_seen"]
    assert ml["map_well_seen_within_0.2m"] == pytest.approx(known["map_well_seen_within_0.2m"], abs=0.25)
    # replay reads the recorded config (association ml) and scores the map the same way
    code, err = invoke(["replay", str(tmp_path / "ml" / "run.mcap"), "-o", str(tmp_path / "again"), *QUIET])
    assert code == 0, err
    again = summary(tmp_path / "again")
    assert again["map_landmarks"] == ml["map_landmarks"] and again["map_rmse_m"] == pytest.approx(ml["map_rmse_m"])


# --- an output folder is never silently empty -------------------------------------------------------------------


@pytest.fixture
def only_plugins(monkeypatch):
    """Set SLAMCORE_PLUGINS for in-process commands; the full registry is loaded again after."""
    from slamcore.plugins import get_registry

    def choose(value: str) -> None:
        monkeypatch.setenv("SLAMCORE_PLUGINS", value)
        get_registry(reload=True)

    yield choose
    monkeypatch.delenv("SLAMCORE_PLUGINS", raising=False)
    get_registry(reload=True)


def test_out_without_a_sink_that_writes_is_refused_through_run_and_replay(tmp_path, only_plugins):
    code, err = invoke(["run", SIM, "-o", str(tmp_path / "base"), "--set", "steps=5", *QUIET])
    assert code == 0, err
    only_plugins("numpy,sim,mcap")
    for argv, out in ((["run", SIM], tmp_path / "D"), (["replay", str(tmp_path / "base" / "run.mcap")],
                                                       tmp_path / "R")):
        code, err = invoke([*argv, "-o", str(out), "--set", "steps=3", "--no-progress"])
        lines = errors(err)
        assert code == 2 and len(lines) == 1, err
        assert "`sinks` plugin" in lines[0] and "SLAMCORE_PLUGINS=numpy,sim,mcap" in lines[0] and str(out) in lines[0]
        assert not out.exists() and not out.with_name(out.name + ".partial").exists()
    # without --out nothing is written, so nothing is refused
    code, err = invoke(["run", SIM, "--set", "steps=3", "--no-progress"])
    assert code == 0, err
    # with the sinks plugin chosen too, the folder is written whole
    only_plugins("numpy,sim,sinks")
    code, err = invoke(["run", SIM, "-o", str(tmp_path / "D"), "--set", "steps=3", *QUIET])
    assert code == 0 and (tmp_path / "D" / "summary.json").exists(), err


def test_only_sinks_that_write_no_file_are_refused_for_an_out_folder():
    from slamcore.errors import ConfigError
    from slamcore.session import check_sinks_write
    from slamcore.sinks.files import FilesSink
    from slamcore.sinks.progress import ProgressSink

    with pytest.raises(ConfigError, match="no sink writes files"):
        check_sinks_write("D", [ProgressSink])
    with pytest.raises(ConfigError, match="no sink writes files"):
        check_sinks_write("D", [])
    check_sinks_write("D", [ProgressSink, FilesSink])


# --- every named backend is bound; what a backend lacks is one line ----------------------------------------------

PLUGIN = '''
from slamcore import Backend, hookimpl
from slamcore.reference import kernel

BOUND = []


class HostFB1(Backend):
    """A third party's host-resident backend of FB1 only (the numpy backend runs the other blocks)."""
    name = "newcomer_host"
    blocks = frozenset({"FB1", "FB5"})
    host_resident = True

    def bind(self, spec, state):
        super().bind(spec, state)
        BOUND.append(self.name)

    def compute(self, block, inputs):
        return kernel(self.spec, block)(self.spec, self.state, inputs)


class NoMoves(HostFB1):
    """A device backend (not host-resident) without upload and download."""
    name = "newcomer_nomoves"
    host_resident = False


class NoCompute(Backend):
    name = "newcomer_nocompute"
    blocks = frozenset({"FB1"})
    host_resident = True


@hookimpl
def register_backends(register):
    for cls in (HostFB1, NoMoves, NoCompute):
        register(cls)
'''


@pytest.fixture
def third_party(tmp_path, monkeypatch):
    from slamcore import plugins

    (tmp_path / "newcomer_backends.py").write_text(PLUGIN)
    monkeypatch.syspath_prepend(str(tmp_path))
    good = list(importlib.metadata.entry_points(group="slamcore"))
    extra = importlib.metadata.EntryPoint("newcomer", "newcomer_backends", "slamcore")
    monkeypatch.setattr(plugins, "entry_points", lambda group: [*good, extra])
    plugins.get_registry(reload=True)
    yield sys.modules["newcomer_backends"]
    monkeypatch.undo()
    sys.modules.pop("newcomer_backends", None)
    plugins.get_registry(reload=True)


def test_a_host_resident_third_party_backend_is_bound_and_conforms(tmp_path, third_party):
    code, err = invoke(["run", SIM, "-o", str(tmp_path / "mixed"), "--set", "steps=30", *QUIET,
                        "--set", "backends.FB1=newcomer_host", "--set", "backends.FB5=newcomer_host"])
    assert code == 0, err
    assert third_party.BOUND == ["newcomer_host"]  # bound once, beside numpy (also host-resident)
    assert summary(tmp_path / "mixed")["backends"]["FB1"] == "newcomer_host"
    # the same steps as numpy alone: the third party's blocks ran on the same host arrays
    code, err = invoke(["run", SIM, "-o", str(tmp_path / "numpy"), "--set", "steps=30", *QUIET])
    assert code == 0, err
    assert (tmp_path / "mixed" / "trajectory.tum").read_text() == (tmp_path / "numpy" / "trajectory.tum").read_text()
    code, err = invoke(["conformance", "newcomer_host"])
    assert code == 0 and not errors(err), err


@pytest.mark.parametrize("name, lacks", [("newcomer_nomoves", "upload(), download()"),
                                         ("newcomer_nocompute", "compute()")])
def test_what_a_backend_lacks_is_one_line_in_run_and_conformance(tmp_path, third_party, name, lacks):
    code, err = invoke(["conformance", name])
    lines = errors(err)
    assert code == 1 and len(lines) == 1, err
    assert f"backend '{name}' does not implement {lacks}" in lines[0] and "NotImplementedError" not in err
    out = tmp_path / "out"
    code, err = invoke(["run", SIM, "-o", str(out), "--set", "steps=3", *QUIET, "--set", f"backends.FB1={name}"])
    lines = errors(err)
    assert code == 2 and len(lines) == 1 and f"backends.FB1: backend '{name}' does not implement {lacks}" in lines[0]
    assert not out.exists() and not out.with_name("out.partial").exists()


# --- recorded paths are absolute ---------------------------------------------------------------------------------


def test_a_replays_config_re_runs_from_another_folder(tmp_path, monkeypatch):
    work, elsewhere = tmp_path / "work", tmp_path / "elsewhere"
    work.mkdir()
    elsewhere.mkdir()
    monkeypatch.chdir(work)
    assert invoke(["run", SIM, "-o", "a", "--set", "steps=10", *QUIET])[0] == 0
    code, err = invoke(["replay", "a/run.mcap", "-o", "b", *QUIET])  # a relative log path
    assert code == 0, err
    recorded = yaml.safe_load((work / "b" / "config.yaml").read_text())["source"]["path"]
    assert recorded == str((work / "a" / "run.mcap").resolve())
    monkeypatch.chdir(elsewhere)
    code, err = invoke(["run", str(work / "b" / "config.yaml"), "-o", "c", *QUIET])
    assert code == 0, err
    assert (elsewhere / "c" / "trajectory.tum").read_text() == (work / "b" / "trajectory.tum").read_text()


def test_every_config_door_makes_source_path_absolute(tmp_path, monkeypatch):
    from slamcore.config import load_config, parse_config

    monkeypatch.chdir(tmp_path)
    cfg = parse_config({"source": {"kind": "carmen", "path": "logs/x.clf"}})  # replay's and bench's door
    assert cfg.source.path == str(tmp_path.resolve() / "logs" / "x.clf")
    (tmp_path / "cfgs").mkdir()
    (tmp_path / "cfgs" / "c.yaml").write_text("source:\n  kind: carmen\n  path: data/y.clf\n")
    assert load_config(tmp_path / "cfgs" / "c.yaml").source.path == str(tmp_path.resolve() / "cfgs/data/y.clf")
    assert load_config(None, ["source.kind=carmen", "source.path=z.clf"]).source.path == \
        str(tmp_path.resolve() / "z.clf")
    assert parse_config({"source": {"kind": "sim"}}).source.path is None


# --- --version on every command ------------------------------------------------------------------------------------


def test_version_works_on_every_command():
    from slamcore import __version__
    from slamcore.cli import build_parser, main

    commands = next(a for a in build_parser()._actions if a.dest == "command").choices
    assert {"run", "replay", "sweep", "eval", "conformance", "bench", "export"} <= set(commands)
    for argv in [["--version"], *([c, "--version"] for c in commands), ["run", SIM, "--version"],
                 ["--debug", "eval", "a.tum", "--version"]]:
        out, err = io.StringIO(), io.StringIO()
        with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err), pytest.raises(SystemExit) as ex:
            main(argv)
        assert ex.value.code in (0, None) and out.getvalue() == f"slamcore {__version__}\n" and not err.getvalue(), \
            argv


def test_a_two_dimensional_map_is_scored_on_the_ground_against_points_surveyed_in_space():
    """A survey of points in space (L, 3) against a map of ground positions (L, 2): compared on x, y (hand values:
    0.1 m and 0.2 m), by position and by id."""
    est = np.array([[0.0, 0.0], [5.0, 5.0]])
    truth = np.array([[0.1, 0.0, 2.0], [5.0, 5.2, 1.0], [9.0, 9.0, 9.0]])
    assert np.allclose(map_errors(np.array([0, 1]), est, None, truth, by_id=False), [0.1, 0.2])
    assert np.allclose(map_errors(np.array([7, 8]), est, np.array([7, 8, 9]), truth, by_id=True), [0.1, 0.2])
