"""summary.json is the dump of one model, with the same keys for every source, and its page is the model's."""

import json

from conftest import ROOT
from slamcore.evaluate import RunSummary, summary_markdown


def test_the_summary_page_is_the_models():
    doc = (ROOT / "docs" / "summary.md").read_text()
    assert doc == summary_markdown(), "regenerate: python -m slamcore.evaluate > docs/summary.md"


def test_sources_with_and_without_truth_write_the_same_keys(cli, tmp_path):
    """The simulator has ground truth and landmarks; with no landmarks it has no map truth: the same
    keys either way, null where there is no truth, and both read back into the model."""
    sim, bare = tmp_path / "sim", tmp_path / "bare"
    assert cli("run", "configs/sim.yaml", "--out", str(sim), "--set", "source.steps=30",
               "--set", "output.sinks.plot=false").returncode == 0
    r = cli("run", "configs/sim.yaml", "--out", str(bare), "--set", "source.steps=30", "--set",
            "output.sinks.plot=false",
            "--set", "source.landmarks=0")
    assert r.returncode == 0, r.stderr
    a = json.loads((sim / "summary.json").read_text())
    b = json.loads((bare / "summary.json").read_text())
    assert a.keys() == b.keys() == set(RunSummary.model_json_schema(by_alias=True)["properties"])
    assert a["ate_rmse_m"] is not None and a["map_rmse_m"] is not None
    assert b["map_rmse_m"] is None and b["map_landmarks"] == 0 and b["matches"] is None and b["error"] is None
    RunSummary.model_validate(a)
    RunSummary.model_validate(b)
