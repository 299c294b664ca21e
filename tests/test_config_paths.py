"""Dataset paths resolve as users expect: a config's relative path from the config's folder, a `--set` one from the
working directory, `${SLAMCORE_DATA}` for the shipped real-data configs, from any folder (issue 18, item 2)."""

import json

import pytest
from test_datasets import DATA, UTIAS, need

from conftest import ROOT
from slamcore.config import load_config
from slamcore.errors import ConfigError


def test_a_relative_path_in_a_config_is_taken_from_the_config_folder(tmp_path, monkeypatch):
    (tmp_path / "cfgs").mkdir()
    cfg_file = tmp_path / "cfgs" / "mine.yaml"
    cfg_file.write_text("source:\n  kind: utias\n  path: ../data/MRCLAM_Dataset6\n")
    monkeypatch.chdir("/")
    assert load_config(cfg_file).source.path == str(tmp_path / "data" / "MRCLAM_Dataset6")


def test_a_relative_path_given_with_set_is_taken_from_the_working_directory(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    cfg = load_config(None, ["source.kind=utias", "source.path=here/MRCLAM_Dataset6"])
    assert cfg.source.path == str(tmp_path / "here" / "MRCLAM_Dataset6")


def test_variables_and_home_are_expanded(tmp_path, monkeypatch):
    monkeypatch.setenv("SLAMCORE_DATA", str(tmp_path / "d"))
    monkeypatch.setenv("HOME", str(tmp_path / "h"))
    assert load_config(None, ["source.path=${SLAMCORE_DATA}/x"]).source.path == str(tmp_path / "d" / "x")
    assert load_config(None, ["source.path=$SLAMCORE_DATA/y"]).source.path == str(tmp_path / "d" / "y")
    assert load_config(None, ["source.path=~/z"]).source.path == str(tmp_path / "h" / "z")


def test_an_unset_variable_names_itself_and_what_to_set(monkeypatch):
    monkeypatch.delenv("SLAMCORE_DATA", raising=False)
    with pytest.raises(ConfigError, match=r"utias.yaml: source.path.*needs \$SLAMCORE_DATA, which is not "
                                          r"set; export SLAMCORE_DATA="):
        load_config(ROOT / "configs" / "utias.yaml")


def test_shipped_config_runs_from_any_folder_with_slamcore_data(cli, tmp_path):
    need(UTIAS)
    out = tmp_path / "run"
    r = cli("run", str(ROOT / "configs" / "utias.yaml"), "--out", "run", "--set", "source.duration_s=20",
            "--set", "output.sinks.plot=false", "--set", "output.sinks.mcap=false", cwd=tmp_path,
            env={"SLAMCORE_DATA": str(DATA.resolve())})
    assert r.returncode == 0, r.stderr
    assert json.loads((out / "summary.json").read_text())["steps"] > 0
    recorded = (out / "config.yaml").read_text()
    assert f"path: {UTIAS.resolve()}" in recorded  # the resolved config records where the data was


def test_shipped_config_without_slamcore_data_is_one_line_exit_2(cli, tmp_path):
    r = cli("run", str(ROOT / "configs" / "victoria_park.yaml"), "--out", "run", cwd=tmp_path,
            env={"SLAMCORE_DATA": None})
    lines = r.stderr.strip().splitlines()
    assert r.returncode == 2 and len(lines) == 1, r.stderr
    assert "SLAMCORE_DATA" in lines[0] and "not set" in lines[0]
    assert not (tmp_path / "run").exists()


def test_a_missing_dataset_says_where_it_looked(cli, tmp_path):
    r = cli("run", str(ROOT / "configs" / "utias.yaml"), cwd=tmp_path,
            env={"SLAMCORE_DATA": str(tmp_path / "nowhere")})
    lines = r.stderr.strip().splitlines()
    assert r.returncode == 2 and len(lines) == 1, r.stderr
    assert str(tmp_path / "nowhere" / "utias-mrclam" / "MRCLAM_Dataset6") in lines[0]
