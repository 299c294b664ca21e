"""A non-editable install carries every file the code reads at run time: kernels, shaders, scene sources."""

import fnmatch
from pathlib import Path

import pytest

tomllib = pytest.importorskip("tomllib")  # Python 3.11+
ROOT = Path(__file__).resolve().parents[1]


def test_every_runtime_file_is_package_data():
    data = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]["package-data"]
    missing = []
    for top in ("slamcore", "sensors", "plugins"):
        for f in (ROOT / top).rglob("*"):
            if not f.is_file() or f.suffix in (".py", ".pyc", ".md") or "__pycache__" in f.parts:
                continue
            rel = f.relative_to(ROOT)
            covered = False
            for depth in range(1, len(rel.parts)):
                package, inside = ".".join(rel.parts[:depth]), "/".join(rel.parts[depth:])
                covered |= any(fnmatch.fnmatch(inside, pat) and pat.count("/") == inside.count("/")
                               for pat in data.get(package, []))
            if not covered:
                missing.append(str(rel))
    assert not missing, f"not in [tool.setuptools.package-data]: {missing}"
