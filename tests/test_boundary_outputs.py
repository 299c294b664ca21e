"""Issue 27, rule 1: nothing slamcore did not create is ever replaced, truncated or followed.

Each test tries the rule through several doors (run, replay, sweep, export, recover, import, plot, bench) and checks
it against independent truth: the exit code, the one error line, and the bytes of the files that must be untouched.
Everything runs in this process (`fuzz.invoke`) with runs of 3 steps."""

from __future__ import annotations

import hashlib
import json
import os
import struct
import sys
from pathlib import Path

import pytest
from fuzz import invoke

from slamcore.errors import ConfigError
from slamcore.outdir import (
    BENCH_JSON,
    MCAP,
    PNG,
    RUN_MARK,
    SWEEP_MARK,
    TUM,
    check_output_file,
    is_marked,
    write_output,
)

ROOT = Path(__file__).resolve().parents[1]
SIM = str(ROOT / "configs" / "sim.yaml")
QUICK = ["--set", "steps=3", "--set", "output.sinks.plot=false"]


def digest(folder: Path) -> dict[str, str]:
    """Every entry under `folder` (links as their target text, never followed) with its content's hash."""
    out = {}
    for p in sorted(folder.rglob("*")):
        key = str(p.relative_to(folder))
        if p.is_symlink():
            out[key] = "link -> " + os.readlink(p)
        elif p.is_file():
            out[key] = hashlib.sha256(p.read_bytes()).hexdigest()
        else:
            out[key] = "dir" if p.is_dir() else "other"
    return out


def refused(argv: list[str], *words: str, code: int = 2) -> str:
    """Run `slamcore ARGV`; assert it exits `code` with exactly one error line holding `words`; return the line."""
    got, err = invoke(argv)
    lines = [ln for ln in err.splitlines() if ln.strip() and not ln.startswith("slamcore: warning:")]
    assert got == code and len(lines) == 1 and "Traceback" not in err, (got, err)
    assert lines[0].startswith("slamcore: error: "), lines
    for w in words:
        assert w in lines[0], (w, lines[0])
    return lines[0]


def ok(argv: list[str]) -> None:
    got, err = invoke(argv)
    assert got == 0, err


@pytest.fixture(scope="module")
def a_run(tmp_path_factory) -> Path:
    """A finished 3-step run's folder, with run.mcap and its figures (read-only for the tests)."""
    out = tmp_path_factory.mktemp("made") / "run"
    ok(["run", SIM, "-o", str(out), "--set", "steps=3", "--set", "output.sinks.plot=true"])
    return out


def inline_pool(todo: list, report) -> list[dict]:
    """A sweep's pool that runs its jobs here, one after another."""
    from slamcore.sweep import run_job

    rows = [run_job(j) for j in todo]
    for r in rows:
        report(r)
    return rows


def test_a_folder_is_a_runs_only_if_slamcore_marked_it(tmp_path, monkeypatch):
    """The issue's example (`run e/config.yaml -o e` with a notes.md beside it), a folder with only a
    summary.json (no mark either), `-o .` and replay into such a folder: each refused in one line, exit 2, and
    every file left as it was; no .partial folder is made."""
    e = tmp_path / "e"
    e.mkdir()
    (e / "config.yaml").write_text("seed: 3\n")
    (e / "notes.md").write_text("x\n")
    theirs = digest(e)
    refused(["run", str(e / "config.yaml"), "-o", str(e), "--set", "steps=3"], str(e))
    refused(["run", SIM, "-o", str(e), *QUICK], "not a slamcore run's", "config.yaml")
    s = tmp_path / "s"
    s.mkdir()
    (s / "summary.json").write_text('{"steps": 3}\n')
    refused(["run", SIM, "-o", str(s), *QUICK], "not a slamcore run's", "summary.json")
    monkeypatch.chdir(e)
    refused(["run", SIM, "-o", ".", *QUICK], "not a slamcore run's")
    monkeypatch.chdir(tmp_path)
    assert digest(e) == theirs and sorted(p.name for p in e.iterdir()) == ["config.yaml", "notes.md"]
    log = tmp_path / "log.mcap"
    ok(["run", SIM, "-o", str(tmp_path / "r"), *QUICK])
    (tmp_path / "r" / "run.mcap").rename(log)
    before = digest(tmp_path)
    refused(["replay", str(log), "-o", str(s), *QUICK], "not a slamcore run's", "summary.json")
    assert digest(tmp_path) == before
    assert not list(tmp_path.glob("*.partial"))


def test_a_marked_run_folder_is_replaced_whole_and_carries_a_fresh_mark(tmp_path):
    """A folder slamcore made holds `.slamcore-run` (id, pid, time, version); a later run or replay replaces it as
    a whole (a file the first run wrote is gone) with a new id, and an empty folder is taken as new."""
    out = tmp_path / "out"
    ok(["run", SIM, "-o", str(out), "--set", "steps=3", "--set", "output.sinks.plot=true"])
    first = json.loads((out / RUN_MARK).read_text())
    assert {"id", "pid", "version", "created"} <= first.keys() and is_marked(out)
    assert (out / "trajectory.png").exists()
    ok(["replay", str(out / "run.mcap"), "-o", str(tmp_path / "again"), *QUICK])
    ok(["run", SIM, "-o", str(out), *QUICK, "--set", "seed=5"])
    assert not (out / "trajectory.png").exists() and json.loads((out / "summary.json").read_text())["seed"] == 5
    assert json.loads((out / RUN_MARK).read_text())["id"] != first["id"]
    (tmp_path / "empty").mkdir()
    ok(["run", SIM, "-o", str(tmp_path / "empty"), *QUICK])
    assert is_marked(tmp_path / "empty")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["again", "empty", "out"]  # no .partial, no leftovers


def test_a_mark_that_is_a_link_or_a_folder_is_no_mark(tmp_path):
    """`.slamcore-run` must be a regular file in a real folder: a link to one, or a folder of that name, does not
    make a user's folder replaceable."""
    made = tmp_path / "made"
    ok(["run", SIM, "-o", str(made), *QUICK])
    for i, plant in enumerate((lambda p: (p / RUN_MARK).symlink_to(made / RUN_MARK),
                               lambda p: (p / RUN_MARK).mkdir())):
        mine = tmp_path / f"mine{i}"
        mine.mkdir()
        (mine / "data.csv").write_text("1,2\n")
        plant(mine)
        before = digest(mine)
        refused(["run", SIM, "-o", str(mine), *QUICK], "not a slamcore run's")
        assert digest(mine) == before


@pytest.mark.parametrize("plant", ["lock-symlink", "lock-hardlink", "lock-fifo", "partial-symlink",
                                   "out-symlink"])
def test_no_lock_partial_or_out_is_opened_through_a_link(tmp_path, a_run, plant):
    """A link (symbolic or hard) or a FIFO placed where slamcore keeps its lock, its .partial folder or --out
    itself is refused in one line, and the file it points to keeps its bytes (the issue: a linked lock truncated
    its target)."""
    victim = tmp_path / "victim.txt"
    victim.write_text("a user's precious bytes\n")
    theirs = tmp_path / "theirs"
    theirs.mkdir()
    (theirs / "keep.txt").write_text("keep\n")
    out, partial = tmp_path / "o", tmp_path / "o.partial"
    if plant.startswith("lock"):
        partial.mkdir()
        lock = partial / ".slamcore.lock"
        {"lock-symlink": lambda: lock.symlink_to(victim), "lock-hardlink": lambda: os.link(victim, lock),
         "lock-fifo": lambda: os.mkfifo(lock)}[plant]()
    elif plant == "partial-symlink":
        partial.symlink_to(theirs)
    else:
        out.symlink_to(theirs)
    before = digest(tmp_path)
    word = {"lock-symlink": "symbolic link", "lock-hardlink": "a hard link", "lock-fifo": "not a regular file",
            "partial-symlink": "symbolic link", "out-symlink": "symbolic link"}[plant]
    refused(["run", SIM, "-o", str(out), *QUICK], word)
    refused(["replay", str(a_run / "run.mcap"), "-o", str(out), *QUICK], word)
    assert digest(tmp_path) == before
    assert victim.read_text() == "a user's precious bytes\n"


def test_no_command_writes_over_its_own_input(tmp_path, a_run):
    """export L -o L, recover X -o X (also through a symbolic and a hard link), import mcap L -o L, replay L -o
    the folder holding L, run DIR/config.yaml -o DIR (a marked run's folder), plot RUN -o DIR where DIR's figure
    is a hard link to one of the run's files: each refused in one line, the input's bytes unchanged."""
    log = tmp_path / "L.mcap"
    log.write_bytes((a_run / "run.mcap").read_bytes())
    (tmp_path / "soft.mcap").symlink_to(log)
    os.link(log, tmp_path / "hard.mcap")
    before = digest(tmp_path)
    for cmd in ("export", "recover"):
        for out in ("L.mcap", "soft.mcap", "hard.mcap"):
            refused([cmd, str(log), "-o", str(tmp_path / out)], "input" if out != "soft.mcap" else "")
    refused(["import", "mcap", str(log), "-o", str(log)], "is the command's input")
    assert digest(tmp_path) == before

    holder = tmp_path / "holder"
    ok(["run", SIM, "-o", str(holder), *QUICK])  # a marked run's folder: replaceable, but not while it is read
    h = digest(holder)
    refused(["replay", str(holder / "run.mcap"), "-o", str(holder), *QUICK], "holds the command's input")
    refused(["run", str(holder / "config.yaml"), "-o", str(holder), *QUICK], "holds the command's input")
    assert digest(holder) == h

    figs = tmp_path / "figs"
    figs.mkdir()
    run_copy = tmp_path / "runcopy"
    ok(["run", SIM, "-o", str(run_copy), *QUICK])
    os.link(run_copy / "summary.json", figs / "trajectory.png")
    r = digest(run_copy)
    refused(["plot", str(run_copy), "-o", str(figs)], "is the command's input")
    assert digest(run_copy) == r and not (figs / "diagnostics.png").exists()


def test_single_file_outputs_replace_only_a_file_of_their_kind_slamcore_wrote(tmp_path, a_run):
    """export -o, recover -o, import -o, bench --json, bench --plot, plot -o: a user's file there is refused with
    one line saying to remove it (its bytes kept); a file the same command wrote is replaced; a link, a folder or
    a FIFO is refused."""
    log = str(a_run / "run.mcap")
    user = tmp_path / "user.dat"
    user.write_text("mine\n")
    records = tmp_path / "b.json"
    cases = [
        (["export", log, "-o"], "t.tum", "a TUM file slamcore exported"),
        (["recover", log, "-o"], "r.mcap", "a slamcore MCAP"),
        (["import", "mcap", log, "-o"], "i.mcap", "a slamcore MCAP"),
        (["bench", "--particles", "8", "--steps", "2", "--repeats", "1", "--json"], str(records),
         "slamcore bench records"),
    ]
    for argv, name, kind in cases:
        target = tmp_path / name
        refused([*argv, str(user)], f"is not {kind}", "remove it or choose another")
        assert user.read_text() == "mine\n"
        ok([*argv, str(target)])
        first = target.read_bytes()
        ok([*argv, str(target)])  # its own kind: replaced (whole)
        assert target.stat().st_size and (name != "t.tum" or target.read_bytes() == first)
        for special in ("link", "dir", "fifo"):
            p = tmp_path / f"{special}-{Path(name).name}"
            {"link": lambda p=p: p.symlink_to(user), "dir": lambda p=p: p.mkdir(),
             "fifo": lambda p=p: os.mkfifo(p)}[special]()
            refused([*argv, str(p)], {"link": "symbolic link", "dir": "a folder", "fifo": "not a regular"}[special])
        assert user.read_text() == "mine\n"
    png = tmp_path / "b.png"
    refused(["bench", "--from-json", str(records), "--plot", str(user)], "is not a figure slamcore drew")
    ok(["bench", "--from-json", str(records), "--plot", str(png)])
    ok(["bench", "--from-json", str(records), "--plot", str(png)])
    refused(["bench", "--from-json", str(records), "--plot", str(records)], "is the command's input")
    figs = tmp_path / "figs"
    figs.mkdir()
    (figs / "diagnostics.png").write_bytes(b"\x89PNG\r\n\x1a\n not slamcore's")
    refused(["plot", str(a_run), "-o", str(figs)], "is not a figure slamcore drew")
    assert (figs / "diagnostics.png").read_bytes() == b"\x89PNG\r\n\x1a\n not slamcore's"
    assert not (figs / "trajectory.png").exists()  # refused before either figure is drawn
    ok(["plot", str(a_run), "-o", str(tmp_path / "figs2")])
    ok(["plot", str(a_run), "-o", str(tmp_path / "figs2")])
    leftovers = [p.name for p in tmp_path.rglob("*.partial")]
    assert leftovers == [], leftovers


def test_recover_and_import_never_write_through_a_linked_partial(tmp_path, a_run):
    """The temporary file a single output is written to is new and random (O_EXCL | O_NOFOLLOW): a link a user
    left at `OUT.partial` (where recover used to write) keeps pointing at an untouched file."""
    victim = tmp_path / "victim.txt"
    victim.write_text("keep me\n")
    for cmd in (["recover", str(a_run / "run.mcap")], ["import", "mcap", str(a_run / "run.mcap")]):
        out = tmp_path / f"{cmd[0]}.mcap"
        (tmp_path / f"{cmd[0]}.mcap.partial").symlink_to(victim)
        ok([*cmd, "-o", str(out)])
        assert victim.read_text() == "keep me\n" and (tmp_path / f"{cmd[0]}.mcap.partial").is_symlink()
        assert out.read_bytes().startswith(b"\x89MCAP0\r\n")
        ok(["info", "--verify", "--no-config", str(out)])


def test_a_sweep_writes_only_into_folders_it_made(tmp_path, monkeypatch):
    """`sweep --out DIR` over a user's sweep.csv is refused before any job runs; a sweep's folder is marked
    `.slamcore-sweep` and a later sweep into it is fine; a job folder holding a user's file is not replaced (its
    row failed, its files and no job.json of slamcore's in it) while the other jobs run."""
    from slamcore import sweep

    mine = tmp_path / "mine"
    mine.mkdir()
    (mine / "sweep.csv").write_text("my,own,table\n")
    before = digest(mine)
    refused(["sweep", SIM, "--seeds", "1", "--set", "steps=3", "--out", str(mine), "--jobs", "1"],
            "not a slamcore sweep's", "sweep.csv")
    assert digest(mine) == before

    out = tmp_path / "sw"
    jobs = sweep.plan([SIM], [1, 2, 3], [], ["steps=3"], out)
    rows, _ = sweep.sweep(jobs[:1], out, inline_pool, ["ate_rmse_m"], report=lambda s: None)
    assert rows[0]["status"] == "ok" and is_marked(out, SWEEP_MARK) and is_marked(jobs[0].out)
    assert (out / "sweep.csv").exists() and (Path(jobs[0].out) / "job.json").exists()
    taken = Path(jobs[1].out)  # a folder of the user's where a later job of the same sweep would go
    taken.mkdir(parents=True)
    (taken / "job.json").write_text('{"mine": true}\n')
    Path(jobs[0].out, "job.json").write_text("{}")  # (not done: its job runs again, into its marked folder)
    rows, _ = sweep.sweep(jobs, out, inline_pool, ["ate_rmse_m"], report=lambda s: None)
    assert [r["status"] for r in rows] == ["ok", "failed", "ok"] and "not a slamcore run's" in rows[1]["error"]
    assert json.loads((taken / "job.json").read_text()) == {"mine": True}
    assert sorted(p.name for p in taken.iterdir()) == ["job.json"]
    (out / "sweep.md").unlink()
    (out / "sweep.md").symlink_to(mine / "sweep.csv")
    with pytest.raises(ConfigError, match="symbolic link"):
        sweep.sweep(jobs[:1], out, inline_pool, ["ate_rmse_m"], report=lambda s: None)
    assert digest(mine) == before


def _mcap_by(library: str) -> bytes:
    """The first bytes of an MCAP whose header names `library` (magic, opcode 1, length, profile, library)."""
    body = struct.pack("<I", 0) + struct.pack("<I", len(library)) + library.encode()
    return b"\x89MCAP0\r\n" + b"\x01" + struct.pack("<Q", len(body)) + body


@pytest.mark.parametrize(("kind", "theirs", "ours"), [
    (MCAP, _mcap_by("rosbag2"), _mcap_by("slamcore recover")),
    (TUM, b"0.0 1 2 0 0 0 0 1\n", b"# slamcore export: /slam/pose\n0.0 1 2 0 0 0 0 1\n"),
    (PNG, b"\x89PNG\r\n\x1a\n....tEXtSoftware\x00matplotlib", b"\x89PNG\r\n\x1a\n....tEXtSoftware\x00slamcore"),
    (BENCH_JSON, b'[{"backend": "numpy"}]', b'[{"backend": "numpy", "particles": 8, "block": "FB1"}]'),
])
def test_a_file_of_slamcores_kind_is_recognised_by_its_own_mark(tmp_path, kind, theirs, ours):
    """The recognisers, by hand-made bytes: an MCAP of another writer, a TUM file without slamcore's first line,
    a PNG another program drew, JSON that is not bench records are refused; slamcore's own are not."""
    p = tmp_path / "f"
    p.write_bytes(theirs)
    with pytest.raises(ConfigError, match="remove it or choose another"):
        check_output_file(p, kind)
    p.write_bytes(ours)
    check_output_file(p, kind)


def test_an_output_is_whole_or_absent(tmp_path):
    """write_output writes a temporary file beside the output and renames it: a writer that fails half way
    leaves the earlier file's bytes and no temporary file."""
    p = tmp_path / "t.tum"
    write_output(p, TUM, "# slamcore export: /slam/pose\n1 2\n")
    first = p.read_bytes()

    def half(f) -> None:
        f.write(b"# slamcore half")
        raise OSError(28, "No space left on device")

    with pytest.raises(OSError):
        write_output(p, TUM, half)
    assert p.read_bytes() == first and [q.name for q in tmp_path.iterdir()] == ["t.tum"]


# ---- rule 1: the mark is a manifest of what the run wrote ---------------------------------------------------------

def _entries(folder: Path) -> set[str]:
    """Every entry under `folder` as the manifest names it (folders with a trailing /), the mark aside."""
    return {str(p.relative_to(folder)) + ("/" if p.is_dir() and not p.is_symlink() else "")
            for p in folder.rglob("*")} - {RUN_MARK}


@pytest.mark.parametrize("plant, entry", [
    (lambda o: (o / "notes.md").write_text("precious\n"), "notes.md"),
    (lambda o: ((o / "analysis").mkdir(), (o / "analysis" / "a.txt").write_text("precious\n")), "analysis/"),
    (lambda o: (o / "config.yaml.orig").symlink_to(o / "config.yaml"), "config.yaml.orig"),
])
def test_a_run_folder_holding_anything_its_run_did_not_write_is_refused(tmp_path, plant, entry):
    """The issue's #7/#8: a user's file, folder or link added to a finished run's folder makes it the user's. `run`
    and `replay` into it are refused (exit 2, one line naming the entry) and every byte there stays; once the entry
    is moved out, the folder is the run's again and is replaced."""
    out = tmp_path / "o"
    ok(["run", SIM, "-o", str(out), *QUICK])
    log = tmp_path / "log.mcap"
    log.write_bytes((out / "run.mcap").read_bytes())
    assert json.loads((out / RUN_MARK).read_text())["files"] == sorted(_entries(out))  # the list is the folder
    plant(out)
    before = digest(out)
    for argv in (["run", SIM, "-o", str(out), *QUICK], ["replay", str(log), "-o", str(out), *QUICK]):
        line = refused(argv, str(out), f"'{entry}'", "did not write")
        assert line.count(f"'{entry}'") == 2  # named, and what to do with it
        assert digest(out) == before and not (tmp_path / "o.partial").exists()
    moved = tmp_path / "moved"
    (out / entry.rstrip("/")).rename(moved)
    ok(["run", SIM, "-o", str(out), *QUICK, "--set", "seed=9"])
    assert json.loads((out / "summary.json").read_text())["seed"] == 9


def test_a_copied_mark_makes_no_folder_a_runs(tmp_path, a_run):
    """The issue's #9: `.slamcore-run` copied from a run into a folder of the user's lists that run's files, not
    the user's: `run`, `replay` and a sweep's job are refused, and the user's files keep their bytes."""
    from slamcore.sweep import Job, run_job

    mine = tmp_path / "mine"
    mine.mkdir()
    (mine / RUN_MARK).write_bytes((a_run / RUN_MARK).read_bytes())
    (mine / "thesis.tex").write_text("\\documentclass{article}\n")
    (mine / "summary.json").write_text('{"mine": true}\n')  # a name the copied list holds: the other is refused
    before = digest(mine)
    refused(["run", SIM, "-o", str(mine), *QUICK], "'thesis.tex'", "not a slamcore run's")
    refused(["replay", str(a_run / "run.mcap"), "-o", str(mine), *QUICK], "'thesis.tex'")
    row = run_job(Job(SIM, ("steps=3", "output.sinks.plot=false"), (), 1, str(mine)))
    assert row["status"] == "failed" and "'thesis.tex'" in row["error"]
    assert digest(mine) == before
    mark = json.loads((a_run / RUN_MARK).read_text())
    del mark["files"]  # a mark without a list (an older slamcore's, or hand-made): nothing in the folder is its run's
    (mine / RUN_MARK).write_text(json.dumps(mark))
    (mine / "thesis.tex").unlink()
    before = digest(mine)
    refused(["run", SIM, "-o", str(mine), *QUICK], "'summary.json'", "lists no files")
    assert digest(mine) == before


def test_what_slamcore_writes_into_a_marked_folder_later_joins_its_list(tmp_path):
    """`plot RUN` (its figures into the run's folder) and a sweep's `job.json` are slamcore's files: they are added
    to the mark's list, so a later run or job still replaces the folder; a file the user adds beside them does not
    join the list, and the folder is then refused."""
    from slamcore.outdir import manifest
    from slamcore.sweep import Job, run_job

    out = tmp_path / "o"
    ok(["run", SIM, "-o", str(out), *QUICK])
    ok(["plot", str(out)])
    assert {"trajectory.png", "diagnostics.png"} <= manifest(out) and manifest(out) == _entries(out)
    ok(["run", SIM, "-o", str(out), *QUICK])
    assert not (out / "trajectory.png").exists()

    job = Job(SIM, ("steps=3", "output.sinks.plot=false"), (), 1, str(tmp_path / "job"))
    assert run_job(job)["status"] == "ok" and "job.json" in manifest(job.out) == _entries(Path(job.out))
    assert run_job(job)["status"] == "ok"  # its own folder, job.json included, replaced
    bad = Job(SIM, ("steps=3", "nope=1"), (), 1, str(tmp_path / "bad"))  # fails before its run makes a folder
    assert run_job(bad)["status"] == "failed" and manifest(bad.out) == {"job.json"}
    (Path(job.out) / "plots").mkdir()
    (Path(job.out) / "plots" / "mine.png").write_bytes(b"mine")
    before = digest(Path(job.out))
    row = run_job(job)
    assert row["status"] == "failed" and "'plots/'" in row["error"] and digest(Path(job.out)) == before


def test_a_sweeps_tables_are_replaced_only_when_its_mark_lists_them(tmp_path):
    """A sweep's folder is never replaced as a whole: a user's file beside the tables stays, and a table the
    sweep did not write (not in `.slamcore-sweep`'s list) is refused, its bytes kept."""
    from slamcore import sweep
    from slamcore.outdir import manifest

    out = tmp_path / "sw"
    jobs = sweep.plan([SIM], [1], [], ["steps=3", "output.sinks.plot=false"], out)
    sweep.sweep(jobs, out, inline_pool, ["ate_rmse_m"], report=lambda s: None)
    assert {"sweep.csv", "sweep.json", "sweep.md"} <= manifest(out, SWEEP_MARK)
    (out / "notes.md").write_text("mine\n")
    sweep.sweep(jobs, out, inline_pool, ["ate_rmse_m"], report=lambda s: None)  # done already: tables rewritten
    assert (out / "notes.md").read_text() == "mine\n" and "notes.md" not in manifest(out, SWEEP_MARK)
    (out / "sweep.md").unlink()
    (out / SWEEP_MARK).write_text(json.dumps({**json.loads((out / SWEEP_MARK).read_text()),
                                              "files": ["sweep.csv", "sweep.json"]}))
    (out / "sweep.md").write_text("my own table\n")
    with pytest.raises(ConfigError, match="sweep.md: exists and is not a file slamcore wrote"):
        sweep.sweep(jobs, out, inline_pool, ["ate_rmse_m"], report=lambda s: None)
    assert (out / "sweep.md").read_text() == "my own table\n"


# ---- rule 2, sinks: read-only arrays, a failing wants, the summary of a failing on_finish --------------------------

def user_sink(hooks: dict, wants=None) -> type:
    """A sink class (writing no files of its own) whose `hooks` (name -> function(self, arg)) do what a test needs;
    `wants` (function(cls, config, out)): whether a run builds it (always, by default)."""
    from slamcore.sinks import Sink

    for name, fn in hooks.items():
        fn.__name__ = name  # (as a plugin's own `def on_step` is named)
    body = {"name": "user_sink", "writes_files": False, **hooks,
            "wants": classmethod(wants or (lambda cls, config, out: True))}
    return type("UserSink", (Sink,), body)


@pytest.fixture
def plug(monkeypatch):
    """plug(cls, first=False): `cls` among the registry's sinks, after the built-in ones or before them."""
    from slamcore.plugins import get_registry

    reg = get_registry()

    def put(cls, first: bool = False) -> None:
        sinks = {"user_sink": cls, **reg.sinks} if first else {**reg.sinks, "user_sink": cls}
        monkeypatch.setattr(reg, "sinks", sinks)

    return put


def _finished(out: Path, error: str | None) -> dict:
    """The run's folder is in place with summary.json (strict JSON) and a whole run.mcap, both holding `error`."""
    from slamcore.record.reader import info

    assert out.is_dir() and not out.with_name(out.name + ".partial").exists()
    summary = json.loads((out / "summary.json").read_text())
    assert summary["error"] == error, summary
    assert json.loads(info(out / "run.mcap")["summary"])["error"] == error
    return summary


WRITES = {  # a sink writing into what it was handed
    "fetch": ("on_step", lambda self, r: r.particles.fetch("pose")["pose"].__setitem__(slice(None), 1e9)),
    "item": ("on_step", lambda self, r: r.particles["lm_mean"].__setitem__(slice(None), 0.0)),
    "best_map": ("on_step", lambda self, r: r.particles.best_map()[0].__setitem__(slice(None), 0.0)),
    "pose": ("on_step", lambda self, r: r.pose.__setitem__(0, 1e9)),
    "inputs": ("on_step", lambda self, r: r.inputs.controls.__setitem__(slice(None), 0.0)),
    "truth": ("on_step", lambda self, r: r.step.truth.__setitem__(0, 1e9)),
    "result": ("on_finish", lambda self, r: r.estimate.__setitem__(slice(None), 0.0)),
    "result_particles": ("on_finish", lambda self, r: r.particles["log_weight"].__setitem__(slice(None), 0.0)),
}


@pytest.mark.parametrize("what", sorted(WRITES))
def test_arrays_handed_to_a_sink_are_read_only(tmp_path, plug, what):
    """The issue's #84: a sink that writes into the particle view, the record or the result raises inside its own
    hook: one line naming the sink and the hook (exit 1), and the filter runs on as if the sink were not there: a
    sink that catches the error leaves trajectory.tum and the map score byte for byte a clean run's."""
    hook, write = WRITES[what]
    clean = tmp_path / "clean"
    ok(["run", SIM, "-o", str(clean), *QUICK])
    plug(user_sink({hook: write}))
    line = refused(["run", SIM, "-o", str(tmp_path / "o"), *QUICK], "sink 'user_sink'", f"failed in {hook}",
                   "read-only", code=1)
    _finished(tmp_path / "o", line.removeprefix("slamcore: error: ").split(" (the ")[0])
    tried = []

    def tolerant(self, r) -> None:
        try:
            write(self, r)
        except ValueError as exc:
            tried.append(str(exc))

    plug(user_sink({hook: tolerant}))
    ok(["run", SIM, "-o", str(tmp_path / "t"), *QUICK])
    assert tried and all("read-only" in t for t in tried)
    for name in ("trajectory.tum", "dead_reckoning.tum"):
        assert (tmp_path / "t" / name).read_bytes() == (clean / name).read_bytes()
    answer = ("steps", "observations", "ate_rmse_m", "map_rmse_m", "map_landmarks", "pose_nees_mean", "resamples",
              "max_jump_m", "error")
    a, b = (json.loads((p / "summary.json").read_text()) for p in (clean, tmp_path / "t"))
    assert {k: a[k] for k in answer} == {k: b[k] for k in answer}


def test_a_sink_whose_wants_raises_leaves_the_other_sinks_finished(tmp_path, plug, a_run):
    """The issue's #79: `wants` raising (or calling sys.exit) is that sink's failure: one line naming it and
    `wants`, exit 1, and the other sinks are made and finish (summary.json with the error, a whole run.mcap), in
    `run` and in `replay` alike."""
    for i, raises in enumerate((lambda cls, config, out: 1 / 0, lambda cls, config, out: sys.exit(0))):
        plug(user_sink({}, wants=raises))
        for argv in (["run", SIM, *QUICK], ["replay", str(a_run / "run.mcap"), *QUICK]):
            out = tmp_path / f"{argv[0]}{i}"
            line = refused([*argv, "-o", str(out)], "sink 'user_sink'", "failed in wants", code=1)
            assert ("ZeroDivisionError" if i == 0 else "sys.exit(0)") in line
            assert _finished(out, line.removeprefix("slamcore: error: ").split(" (the ")[0])["steps"] == 0


@pytest.mark.parametrize("first", [False, True])
@pytest.mark.parametrize("fails, what", [(lambda self, r: 1 / 0, "ZeroDivisionError"),
                                         (lambda self, r: sys.exit(0), "called sys.exit(0)")])
def test_the_summary_records_a_sink_that_fails_in_on_finish(tmp_path, plug, a_run, first, fails, what):
    """The issue's #85/#86: a sink's on_finish raising or exiting is the run's error (exit 1, one line), and the
    summary says so: summary.json and run.mcap's recorded summary hold that line, whether the sink was registered
    before the built-in sinks or after them, in `run` and in `replay`; the steps are all there."""
    plug(user_sink({"on_finish": fails}), first=first)
    for argv in (["run", SIM, *QUICK], ["replay", str(a_run / "run.mcap"), *QUICK]):
        out = tmp_path / argv[0]
        line = refused([*argv, "-o", str(out)], "sink 'user_sink'", f"failed in on_finish: {what}", code=1)
        assert _finished(out, line.removeprefix("slamcore: error: "))["steps"] == 3
        assert len((out / "trajectory.tum").read_text().splitlines()) == 3


# ---- rule 1: a .partial slamcore did not make; an import's dataset ------------------------------------------------

def test_a_partial_slamcore_did_not_make_is_refused_before_anything_is_created_in_it(tmp_path, a_run):
    """A user's `OUT.partial` (no mark) holding a file, or a folder, is refused in one line (exit 2) by `run` and
    `replay` before anything is created in it: no lock, no mark, its entries' bytes unchanged, and no `OUT`."""
    for i, argv in enumerate((["run", SIM, *QUICK], ["replay", str(a_run / "run.mcap"), *QUICK])):
        for entry in ("keep", "sub"):
            out = tmp_path / f"o{i}{entry}"
            partial = out.with_name(out.name + ".partial")
            partial.mkdir()
            if entry == "keep":
                (partial / "keep").write_text("x\n")
            else:
                (partial / "sub").mkdir()
                (partial / "sub" / "data.csv").write_text("1,2\n")
            before = digest(partial)
            refused([*argv, "-o", str(out)], str(partial), f"'{entry}'", "move it away")
            assert digest(partial) == before and not out.exists()
            assert not os.path.lexists(partial / ".slamcore.lock") and not os.path.lexists(partial / RUN_MARK)


@pytest.mark.parametrize("kind, is_file", [("kitti", False), ("utias", False), ("vehicle", False),
                                           ("carmen", True)])
def test_an_import_never_writes_into_or_over_its_dataset(tmp_path, kind, is_file):
    """Whatever the source, the import's dataset (`source.path`: a folder or a file, given directly or through a
    symbolic link) is its input: `import KIND DS -o DS/new.mcap` (a new file inside it, or deeper) and `-o` the
    dataset file itself are refused in one line (exit 2) before the source is read, and nothing in it changes."""
    ds = tmp_path / ("data.log" if is_file else "DS")
    if is_file:
        ds.write_text("FLASER 0\n")
        outs = [ds]
    else:
        (ds / "sub").mkdir(parents=True)
        (ds / "notes.txt").write_text("mine\n")
        outs = [ds / "new.mcap", ds / "sub" / "new.mcap"]
    link = tmp_path / "link"
    link.symlink_to(ds)
    before = digest(tmp_path)
    for given in (ds, link):
        for out in [*outs, *(link / o.relative_to(ds) for o in outs if not is_file)]:
            refused(["import", kind, str(given), "-o", str(out)], "the command's input",
                    "never writes over what it reads")
    assert digest(tmp_path) == before


# ---- rule 2: a failure before the first step or after the last one reaches the summary --------------------------

def _error(line: str) -> str:
    return line.removeprefix("slamcore: error: ").split(" (the ")[0]


@pytest.mark.parametrize("how", ["raise", "exit", "kbd"])
def test_a_backend_whose_close_fails_is_in_the_summary(tmp_path, monkeypatch, a_run, how):
    """The backends are closed after the last step and before the sinks finish, so a `close` that raises, calls
    sys.exit or raises KeyboardInterrupt (the signals are ignored during the shutdown, so it is the backend's own)
    is the run's error: one line naming the backend and `close`, exit 1, and summary.json and run.mcap's summary
    hold it with every step there, in `run` and in `replay`."""
    from slamcore.reference.backend import NumpyBackend

    def close(self) -> None:
        if how == "raise":
            raise RuntimeError("close boom")
        if how == "exit":
            sys.exit(0)
        raise KeyboardInterrupt

    monkeypatch.setattr(NumpyBackend, "close", close)
    for argv in (["run", SIM, *QUICK], ["replay", str(a_run / "run.mcap"), *QUICK]):
        out = tmp_path / f"{argv[0]}"
        line = refused([*argv, "-o", str(out)], "backend 'numpy'", "failed in close", code=1)
        assert _finished(out, _error(line))["steps"] == 3
        assert len((out / "trajectory.tum").read_text().splitlines()) == 3


def test_a_sensor_whose_constructor_fails_finishes_the_outputs_with_no_steps(tmp_path, monkeypatch, a_run):
    """A plugin failure before the first step is finished like a source's or a backend's: a sensor whose
    constructor raises (or exits) is one line naming it and `__init__`, exit 1, and OUT is in place with 0 steps,
    summary.json and a whole run.mcap holding the error, in `run` and `replay`."""
    from slamcore.plugins import get_registry

    reg = get_registry()
    laser = reg.sensors["laser"]
    for i, fail in enumerate((lambda: 1 / 0, lambda: sys.exit(3))):
        def init(self, *args, fail=fail) -> None:
            fail()

        bad = type("BadSensor", (laser,), {"__init__": init})
        monkeypatch.setattr(reg, "sensors", {**reg.sensors, "bad_sensor": bad})
        for argv in (["run", SIM, *QUICK], ["replay", str(a_run / "run.mcap"), *QUICK]):
            out = tmp_path / f"{argv[0]}{i}"
            line = refused([*argv, "-o", str(out), "--set", "sensor.kind=bad_sensor"], "BadSensor",
                           "failed in __init__", code=1)
            assert _finished(out, _error(line))["steps"] == 0


@pytest.mark.parametrize("first", [False, True])
def test_a_sink_raising_keyboardinterrupt_in_on_finish_is_its_failure(tmp_path, plug, a_run, first):
    """A KeyboardInterrupt a sink raises in on_finish (no signal: they are ignored during the shutdown) is that
    sink's failure: exit 1 (not 130), one line naming it, every other sink finished and the summary holding the
    line, whether it finishes before or after the built-in sinks, in `run` and `replay`."""
    def on_finish(self, r) -> None:
        raise KeyboardInterrupt

    plug(user_sink({"on_finish": on_finish}), first=first)
    for argv in (["run", SIM, *QUICK], ["replay", str(a_run / "run.mcap"), *QUICK]):
        out = tmp_path / argv[0]
        line = refused([*argv, "-o", str(out)], "sink 'user_sink'", "failed in on_finish: KeyboardInterrupt", code=1)
        assert _finished(out, _error(line))["steps"] == 3


# ---- the command line: a closed stdout pipe ---------------------------------------------------------------------

@pytest.mark.parametrize("argv", [["--version"], ["run", "--version"], ["--help"], ["info", "RUN", "--json"],
                                  ["info", "RUN"], ["eval", "RUN", "RUN"]])
def test_a_closed_stdout_pipe_ends_any_command_quietly(a_run, argv):
    """`slamcore ... | head -c0`: the reader closed the pipe. Every command, argparse's own output included, exits
    0 with nothing on stderr (no BrokenPipeError traceback, no 'Exception ignored' at the last flush)."""
    import subprocess

    log, tum = str(a_run / "run.mcap"), str(a_run / "trajectory.tum")
    argv = [{"RUN": log}.get(a, a) for a in argv]
    if argv[0] == "eval":
        argv = ["eval", tum, str(a_run / "groundtruth.tum")]
    r, w = os.pipe()
    os.close(r)  # the reader is gone before slamcore writes
    try:
        done = subprocess.run([sys.executable, "-m", "slamcore.cli", *argv], stdout=w, stderr=subprocess.PIPE,
                              timeout=60, env={**os.environ, "SLAMCORE_PLUGINS": "numpy,sim,sinks"})
    finally:
        os.close(w)
    assert done.returncode == 0 and done.stderr == b"", (done.returncode, done.stderr.decode()[-2000:])
