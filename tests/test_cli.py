"""The command line follows the conventions users expect (issue 18, item 6): --version, -o/--out wherever a command
writes, --json on the commands that report, help on every argument, progress with a total and the time left,
sizes in kB/MB, the aligned ATE beside the unaligned one."""

import argparse
import json

import pytest
from test_datasets import UTIAS, VP, need

from slamcore import __version__
from slamcore.cli import build_parser, size

SHORT = ("--set", "steps=20", "--set", "output.sinks.plot=false")


def subcommands() -> dict[str, argparse.ArgumentParser]:
    action = next(a for a in build_parser()._actions if isinstance(a, argparse._SubParsersAction))
    return dict(action.choices)


def test_version(cli):
    r = cli("--version")
    assert r.returncode == 0 and r.stdout.strip() == f"slamcore {__version__}"


@pytest.mark.parametrize("command", sorted(subcommands()))
def test_every_argument_has_help(command):
    missing = [a.dest for a in subcommands()[command]._actions if not a.help]
    assert not missing, f"slamcore {command}: no help for {missing}"
    assert "--debug" in subcommands()[command].format_help()


def test_out_and_o_on_every_command_that_writes(cli, tmp_path):
    for flag in ("-o", "--out"):
        r = cli("run", "configs/sim.yaml", flag, str(tmp_path / f"run{flag}"), *SHORT)
        assert r.returncode == 0 and (tmp_path / f"run{flag}" / "summary.json").exists(), r.stderr
    r = cli("replay", str(tmp_path / "run-o" / "run.mcap"), "-o", str(tmp_path / "replay"))
    assert r.returncode == 0 and (tmp_path / "replay" / "summary.json").exists(), r.stderr
    r = cli("sweep", "configs/sim.yaml", "--seeds", "1", "--set", "steps=10", "-o", str(tmp_path / "sweep"))
    assert r.returncode == 0 and (tmp_path / "sweep" / "sweep.json").exists(), r.stderr
    r = cli("import", "utias", str(need(UTIAS)), "--robot", "1", "--out", str(tmp_path / "u.mcap"),
            "--set", "source.duration_s=5")
    assert r.returncode == 0 and (tmp_path / "u.mcap").stat().st_size > 0, r.stderr


def test_json_on_run_eval_info_and_conformance(cli, tmp_path):
    out = tmp_path / "a"
    r = cli("run", "configs/sim.yaml", "-o", str(out), "--json", *SHORT)
    assert r.returncode == 0, r.stderr
    printed = json.loads(r.stdout)
    assert printed == json.loads((out / "summary.json").read_text())  # the same figures, all of them
    r = cli("eval", str(out / "trajectory.tum"), str(out / "groundtruth.tum"), "--json")
    ev = json.loads(r.stdout)
    assert ev["pairs"] == 20 and ev["ate_rmse_m"] == pytest.approx(printed["ate_rmse_m"], abs=2e-6)
    info = json.loads(cli("info", str(out / "run.mcap"), "--json").stdout)
    assert {t["topic"] for t in info["topics"]} >= {"/odometry", "/observations"}
    r = cli("conformance", "numpy", "--json", "--particles", "8")
    conf = json.loads(r.stdout)
    assert r.returncode == 0 and conf["passed"] and {b["block"] for b in conf["blocks"]} >= {"FB1", "FB5"}


def test_the_run_prints_the_aligned_ate_beside_the_unaligned(cli, tmp_path):
    r = cli("run", "configs/sim.yaml", "-o", str(tmp_path / "a"), *SHORT)
    s = json.loads((tmp_path / "a" / "summary.json").read_text())
    line = next(ln for ln in r.stdout.splitlines() if ln.startswith("ATE RMSE"))
    assert f"{s['ate_rmse_m']:.3f} m; SE(2)-aligned {s['ate_se2_aligned_rmse_m']:.3f} m" in line
    assert "transfers 0 B" in r.stdout


def test_sizes_read_as_people_read_them():
    assert (size(812), size(3400), size(2_800_000), size(1_552_031_600)) == ("812 B", "3.4 kB", "2.8 MB", "1.55 GB")


def test_a_plain_progress_line_with_the_total_and_time_left_when_not_on_a_terminal(monkeypatch, capsys):
    from slamcore.config import load_config
    from slamcore.run import run
    from slamcore.sinks import progress

    monkeypatch.setattr(progress, "PLAIN_EVERY_S", 0.0)
    run(load_config("configs/sim.yaml", ["steps=4", "output.sinks.plot=false"]))
    lines = [ln for ln in capsys.readouterr().err.splitlines() if ln.startswith("FastSLAM 2.0: step")]
    assert lines[0].startswith("FastSLAM 2.0: step 1 of 4 (25%), 0 s, about ") and lines[0].endswith(" left")
    assert len(lines) == 4 and lines[-1].startswith("FastSLAM 2.0: step 4 of 4 (100%)")
    assert progress.progress_line(880, 6000, 12.0) == \
        "FastSLAM 2.0: step 880 of 6000 (15%), 12 s, about 1 min 10 s left"


@pytest.mark.parametrize("name", ["utias", "victoria_park", "kitti", "mcap"])
def test_datasets_know_their_length_before_the_first_step(name, tmp_path):
    """The bar's total (Source.length) is the number of steps the source then yields."""
    from slamcore.config import load_config
    from slamcore.session import open_source

    if name == "utias":
        sets = [f"source.path={need(UTIAS)}", "source.duration_s=60"]
    elif name == "victoria_park":
        sets = [f"source.path={need(VP)}", "source.duration_s=60"]
    elif name == "kitti":
        from test_kitti import need as kitti

        sets = [f"source.path={kitti()}"]
    else:
        from slamcore.run import run

        run(load_config("configs/sim.yaml", ["steps=30", "output.sinks.plot=false"]), tmp_path / "r", progress=False)
        sets = ["source.kind=mcap", f"source.path={tmp_path / 'r' / 'run.mcap'}"]
    config = None if name == "mcap" else f"configs/{name}.yaml"
    source = open_source(load_config(config, sets))
    assert source.length() == sum(1 for _ in source.steps()) > 0
