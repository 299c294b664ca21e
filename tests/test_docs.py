"""What a reader of the docs relies on. The links: every relative link in the README and docs/*.md names a file or
folder of the repository, and every `#anchor` a heading of the page it points at (as GitHub makes anchors from
headings). The README's figures for the demo: those of the sweep saved beside them."""

import json
import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PAGES = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]
LINK = re.compile(r"(?<!!)\[[^\]]*\]\(([^)\s]+)\)")
FENCE = re.compile(r"^```.*?^```", re.S | re.M)


def slug(heading: str) -> str:
    """GitHub's anchor of a heading: lower case, punctuation dropped (`_` and `-` kept), spaces as hyphens."""
    return re.sub(r"[^\w\- ]", "", heading.strip().lower()).replace(" ", "-")


def anchors(page: Path) -> set[str]:
    text = FENCE.sub("", page.read_text())
    return {slug(m[1]) for m in re.finditer(r"^#+ (.*)$", text, re.M)}


def links(page: Path) -> list[str]:
    return LINK.findall(FENCE.sub("", page.read_text()))


def test_slug_is_githubs():
    assert slug("`source.kind: vehicle`") == "sourcekind-vehicle"
    assert slug("Results over seeds (issue 17, 2026-12-17)") == "results-over-seeds-issue-17-2026-12-17"
    assert slug("Plugin hooks") == "plugin-hooks"


def test_the_guide_links_the_pages_a_user_needs():
    targets = set(links(ROOT / "docs" / "guide.md"))
    for page in ("accuracy.md", "benchmarks.md", "reliability.md", "summary.md", "logging.md",
                 "configuration.md", "architecture.md#plugin-hooks"):
        assert page in targets, page
    assert "docs/guide.md" in links(ROOT / "README.md")


@pytest.mark.parametrize("page", PAGES, ids=lambda p: p.name)
def test_relative_links_resolve(page):
    broken = []
    for target in links(page):
        if re.match(r"[a-z]+:", target):  # https:, mailto:
            continue
        path, _, anchor = target.partition("#")
        dest = (page.parent / path).resolve() if path else page
        if not dest.exists():
            broken.append(f"{target}: no such file")
        elif anchor and dest.suffix == ".md" and anchor not in anchors(dest):
            broken.append(f"{target}: no heading with that anchor")
    assert not broken, f"{page.relative_to(ROOT)}: " + "; ".join(broken)


def test_the_unset_data_variable_points_at_a_section_that_exists(monkeypatch):
    """The one line for an unset SLAMCORE_DATA names a page and a section of it: both are there."""
    from slamcore.config import load_config
    from slamcore.errors import ConfigError

    monkeypatch.delenv("SLAMCORE_DATA", raising=False)
    with pytest.raises(ConfigError) as err:
        load_config(ROOT / "configs" / "utias.yaml", [])
    page, section = re.search(r"\((\S+\.md), '([^']+)'\)", str(err.value)).groups()
    assert slug(section) in anchors(ROOT / page), (page, section)


def test_the_readmes_demo_figures_are_the_saved_sweeps():
    """Each row of the Quick start's table (median, min-max, worst seed) against the sweep.json it names."""
    quick = (ROOT / "README.md").read_text().split("## Quick start", 1)[1].split("\n## ", 1)[0]
    saved = json.loads((ROOT / "benchmarks" / "results" / "readme-demo-2026-12-24.json").read_text())
    assert "benchmarks/results/readme-demo-2026-12-24.json" in quick
    (group,) = saved["groups"]
    assert group["runs"] == 10 and group["failed"] == 0
    assert sorted(r["seed"] for r in saved["rows"]) == list(range(1, 11))
    assert {r["config"] for r in saved["rows"]} == {"configs/sim.yaml"}
    row = r"^\| .*\(`(\w[\w.]*)`\) \| ([\d.]+)( m|%) \| ([\d.]+)-([\d.]+)(?: m|%) \| seed (\d+)"
    rows = re.findall(row, quick, re.M)
    assert len(rows) == 5
    for key, median, unit, low, high, worst in rows:
        q = group[key]
        scale = 100 if unit == "%" else 1
        for shown, value in ((median, q["median"]), (low, q["best"]), (high, q["worst"])):
            assert float(shown) == pytest.approx(value * scale, abs=0.5 * 10 ** -len(shown.partition(".")[2])), key
        # the worst seed: the largest error, or the smallest share within 0.2 m
        pick = min if key == "map_well_seen_within_0.2m" else max
        assert int(worst) == pick(saved["rows"], key=lambda r: r[key])["seed"], key
