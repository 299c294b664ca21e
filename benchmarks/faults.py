"""The fault tests of docs/reliability.md, in one run: random bad inputs, SIGKILL at random times, signals, dead and
stalled cpu_mp workers, two runs into one folder and a full disk; issue 27's classes: symbolic links where outputs
go, a command writing over its own input or a user's files, a plugin raising or exiting, damaged inputs to export,
plot, info, eval, recover and bench, SIGHUP, and the property-based fuzzer. Prints one table and saves the figures
as JSON.

    python benchmarks/faults.py [--fuzz 3000] [--kills 10] [--property 4] [--only PART]
                                [--json benchmarks/results/faults-DATE.json]

Every trial must be clean: exit 0, 1, 2 or 130 as documented, at most one error line, no traceback, no
half-written output folder, and after SIGKILL a log that `slamcore recover` turns into one that replays.
"""

from __future__ import annotations

import argparse
import json
import os
import random
import resource
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests"))

from fuzz import Fuzzer, run_cases, wait_for_steps  # noqa: E402

CLI = [sys.executable, "-m", "slamcore.cli"]
LONG = ["--set", "source.steps=100000", "--set", "output.sinks.plot=false", "--set", "output.sinks.mcap.chunk_kib=64",
        "--no-progress"]


def _cli(*args: str, **kw) -> subprocess.CompletedProcess:
    return subprocess.run([*CLI, *args], capture_output=True, text=True, cwd=ROOT, **kw)


def _errors(stderr: str) -> list[str]:
    return [ln for ln in stderr.splitlines() if ln.strip() and not ln.startswith("slamcore: warning:")]


def _clean(code: int | None, stderr: str, allowed: tuple[int, ...]) -> bool:
    return code in allowed and "Traceback" not in stderr and len(_errors(stderr)) <= 1


def _start(out: Path, *extra: str, **kw) -> subprocess.Popen:
    return subprocess.Popen([*CLI, "run", "configs/sim.yaml", "-o", str(out), *LONG, *extra], cwd=ROOT,
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True, **kw)


def fuzz(work: Path, n: int) -> dict:
    outcomes = run_cases(Fuzzer(work / "fuzz"), range(n), budget_s=3600)
    kinds: dict[str, dict] = {}
    for o in outcomes:
        k = kinds.setdefault(o.case.kind, {"tried": 0, "clean": 0, "exit": {}})
        k["tried"] += 1
        k["clean"] += o.problem is None
        k["exit"][str(o.code)] = k["exit"].get(str(o.code), 0) + 1
    bad = [f"seed {o.case.seed} {o.case.kind} {o.case.mutation}: {o.problem}" for o in outcomes if o.problem]
    return {"tried": len(outcomes), "clean": len(outcomes) - len(bad), "kinds": kinds, "failures": bad[:20]}


def kills(work: Path, n: int, rng: random.Random) -> dict:
    """SIGKILL a run after a random number of steps; recover its log and replay what it holds."""
    trials = []
    for i in range(n):
        out = work / f"kill-{i}" / "run"
        steps = rng.randrange(50, 1500)
        p = _start(out)
        wait_for_steps(out, steps)
        p.kill()
        p.wait()
        partial = out.with_name("run.partial")
        fixed = out.with_name("fixed.mcap")
        rec = _cli("recover", str(partial / "run.mcap"), "-o", str(fixed))
        ver = _cli("info", "--verify", "--json", "--no-config", str(fixed))
        messages = json.loads(ver.stdout)["verify"]["messages"] if ver.returncode == 0 else 0
        rep = _cli("replay", str(fixed), "-o", str(out.with_name("replayed")), "--set", "output.sinks.plot=false",
                   "--no-progress")
        replayed = json.loads((out.with_name("replayed") / "summary.json").read_text())["steps"] \
            if rep.returncode == 0 else 0
        again = _cli("run", "configs/sim.yaml", "-o", str(out), "--set", "steps=3")  # refused: the partial stays
        clean = (rec.returncode == 0 and ver.returncode == 0 and rep.returncode == 0 and again.returncode == 2
                 and "an unfinished run" in again.stderr and not out.exists())
        trials.append({"killed_after_steps": steps, "messages_recovered": messages, "steps_replayed": replayed,
                       "clean": clean})
    return {"tried": n, "clean": sum(t["clean"] for t in trials),
            "messages_recovered": sum(t["messages_recovered"] for t in trials), "trials": trials}


def signals(work: Path, repeats: int) -> dict:
    """SIGTERM, Ctrl-C, Ctrl-C twice 50 ms apart (to the process group, as a terminal sends it), on numpy and
    cpu_mp: exit 130 with summary.json and a log whose steps all read back."""
    from slamcore.record.reader import read_log

    trials = []
    for backend in ("numpy", "cpu_mp"):
        for name, sigs in (("SIGTERM", [signal.SIGTERM]), ("Ctrl-C", [signal.SIGINT]),
                           ("Ctrl-C twice", [signal.SIGINT, signal.SIGINT])):
            for i in range(repeats):
                out = work / f"sig-{backend}-{name.replace(' ', '')}-{i}" / "run"
                p = _start(out, "--set", f"backends.default={backend}", start_new_session=True)
                wait_for_steps(out, 20 + 37 * i)
                for j, s in enumerate(sigs):
                    if j:
                        time.sleep(0.05)
                    os.killpg(p.pid, s)
                _, err = p.communicate(timeout=120)
                ok = _clean(p.returncode, err, (130,)) and (out / "summary.json").exists()
                if ok:
                    steps = json.loads((out / "summary.json").read_text())["steps"]
                    ok = sum(1 for _ in read_log(out / "run.mcap").steps()) == steps
                trials.append({"backend": backend, "signal": name, "exit": p.returncode, "clean": ok,
                               **({} if ok else {"stderr": err.strip()[-400:]})})
    return {"tried": len(trials), "clean": sum(t["clean"] for t in trials), "trials": trials}


def workers(work: Path, repeats: int) -> dict:
    """A cpu_mp worker killed (SIGKILL) or stopped (SIGSTOP) mid-run: exit 1, one line, seconds to fail."""
    trials = []
    for fault, sig in (("dead", signal.SIGKILL), ("stalled", signal.SIGSTOP)):
        for i in range(repeats):
            out = work / f"worker-{fault}-{i}" / "run"
            p = _start(out, "--set", "backends.default=cpu_mp", "--set", "backends.options.cpu_mp.workers=2",
                       "--set", "backends.options.cpu_mp.force_workers=true", "--set",
                       "backends.options.cpu_mp.stall_s=5")
            wait_for_steps(out, 20 + 50 * i)
            kids = subprocess.run(["pgrep", "-P", str(p.pid)], capture_output=True, text=True).stdout.split()
            worker = [c for c in kids if b"spawn_main" in Path(f"/proc/{c}/cmdline").read_bytes()]
            t0 = time.time()
            os.kill(int(worker[0]), sig)
            _, err = p.communicate(timeout=120)
            took = time.time() - t0
            ok = _clean(p.returncode, err, (1,)) and (out / "summary.json").exists()
            trials.append({"fault": fault, "exit": p.returncode, "seconds_to_fail": round(took, 2), "clean": ok,
                           "line": (_errors(err) or [""])[0][:200]})
    return {"tried": len(trials), "clean": sum(t["clean"] for t in trials), "trials": trials}


def same_folder(work: Path, repeats: int) -> dict:
    """A second run into the --out of a running one: exit 2 at once, the first run's folder whole."""
    trials = []
    for i in range(repeats):
        out = work / f"twice-{i}" / "run"
        first = _start(out, "--set", "source.steps=600")
        wait_for_steps(out, 10)
        second = _cli("run", "configs/sim.yaml", "-o", str(out), "--set", "steps=5", "--set", "seed=9")
        _, err = first.communicate(timeout=300)
        s = json.loads((out / "summary.json").read_text())
        ok = (second.returncode == 2 and "another slamcore run" in second.stderr and first.returncode == 0
              and s["seed"] == 1 and s["steps"] == 600)
        trials.append({"second_exit": second.returncode, "first_exit": first.returncode, "clean": ok})
    return {"tried": repeats, "clean": sum(t["clean"] for t in trials), "trials": trials}


def full_disk(work: Path, repeats: int) -> dict:
    """A file-size limit (2 MB) as a full disk: exit 1, one line, the summary written, the log recoverable."""
    def limit():
        signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
        resource.setrlimit(resource.RLIMIT_FSIZE, (2_000_000, 2_000_000))

    trials = []
    for i in range(repeats):
        out = work / f"disk-{i}" / "run"
        r = subprocess.run([*CLI, "run", "configs/sim.yaml", "-o", str(out), *LONG, "--set", f"seed={i + 1}"],
                           cwd=ROOT, capture_output=True, text=True, preexec_fn=limit)
        rec = _cli("recover", str(out / "run.mcap"), "-o", str(out.with_name("fixed.mcap")))
        ok = _clean(r.returncode, r.stderr, (1,)) and (out / "summary.json").exists() and rec.returncode == 0
        trials.append({"exit": r.returncode, "clean": ok, "line": (_errors(r.stderr) or [""])[0][:200]})
    return {"tried": repeats, "clean": sum(t["clean"] for t in trials), "trials": trials}


# --- issue 27's classes: each trial is (name, argv or a callable, what must hold) --------------------------------


def _base_run(work: Path) -> Path:
    """A short finished run (its folder: run.mcap, trajectory.tum, groundtruth.tum, summary.json)."""
    base = work / "base"
    if not (base / "summary.json").exists():
        r = _cli("run", "configs/sim.yaml", "-o", str(base), "--set", "steps=40", "--set", "output.sinks.plot=false",
                 "--set", "output.sinks.mcap.chunk_kib=4", "--no-progress")
        assert r.returncode == 0, r.stderr
    return base


def _copy_run(work: Path, name: str) -> Path:
    import shutil

    dst = work / name
    shutil.copytree(_base_run(work), dst)
    return dst


def _trial(family: list, name: str, argv: list[str], ok_codes: tuple[int, ...], untouched: list[Path],
           timeout: float = 120, **kw) -> None:
    """Run `slamcore ARGV` (a subprocess, `timeout` s at most: a hang is not clean); clean when it ends with one of
    `ok_codes`, one line at most, no traceback, every file of `untouched` byte for byte as before, and no .partial
    left beside them."""
    before = {p: p.read_bytes() if p.is_file() else None for p in untouched}
    try:
        r = _cli(*argv, timeout=timeout, **kw)
        code, err = r.returncode, r.stderr
    except subprocess.TimeoutExpired:
        code, err = None, "hung"
    changed = [str(p) for p, b in before.items() if b is not None and (not p.exists() or p.read_bytes() != b)]
    ok = _clean(code, err, ok_codes) and not changed
    family.append({"trial": name, "exit": code, "clean": ok, "changed": changed,
                   "line": (_errors(err) or [""])[0][:200]})


def _summary(trials: list) -> dict:
    return {"tried": len(trials), "clean": sum(t["clean"] for t in trials), "trials": trials}


def symlinked_outputs(work: Path) -> dict:
    """A symbolic link where slamcore writes (the output folder, its .partial twin, the lock, an exported or
    recovered file, a sweep's table): nothing is opened through it, so the file it points to is untouched."""
    trials: list = []
    base = _base_run(work)
    for i, where in enumerate(["out", "partial", "lock", "export", "recover", "sweep"]):
        d = work / f"link-{where}-{i}"
        d.mkdir()
        victim = d / "victim.txt"
        victim.write_text("a user's file\n")
        out = d / "run"
        quick = ["--set", "steps=3", "--set", "output.sinks.plot=false", "--no-progress"]
        if where == "out":
            out.symlink_to(victim)
            argv = ["run", "configs/sim.yaml", "-o", str(out), *quick]
        elif where == "partial":
            d.joinpath("run.partial").symlink_to(d)
            argv = ["run", "configs/sim.yaml", "-o", str(out), *quick]
        elif where == "lock":
            (d / "run.partial").mkdir()
            (d / "run.partial" / ".slamcore.lock").symlink_to(victim)
            argv = ["run", "configs/sim.yaml", "-o", str(out), *quick]
        elif where == "export":
            (d / "o.tum").symlink_to(victim)
            argv = ["export", str(base / "run.mcap"), "-o", str(d / "o.tum")]
        elif where == "recover":
            (d / "o.mcap").symlink_to(victim)
            argv = ["recover", str(base / "run.mcap"), "-o", str(d / "o.mcap")]
        else:
            (d / "sweep").mkdir()
            (d / "sweep" / "sweep.csv").symlink_to(victim)
            argv = ["sweep", "configs/sim.yaml", "--seeds", "1", "--jobs", "1", "-o", str(d / "sweep"), *quick[:4]]
        _trial(trials, f"a link at {where}", argv, (0, 1, 2), [victim])
    return _summary(trials)


def own_input(work: Path) -> dict:
    """A command told to write over its own input, or over a user's files: refused in one line, the input whole."""
    trials: list = []
    run = _copy_run(work, "own-run")
    log = run / "run.mcap"
    _trial(trials, "export L -o L", ["export", str(log), "-o", str(log)], (1, 2), [log])
    _trial(trials, "recover L -o L", ["recover", str(log), "-o", str(log)], (1, 2), [log])
    _trial(trials, "replay RUN/run.mcap -o RUN", ["replay", str(log), "-o", str(run), "--set", "steps=3",
                                                  "--no-progress"], (1, 2), [log])
    tum = run / "trajectory.tum"
    _trial(trials, "export L -o its trajectory.tum's folder file", ["export", str(log), "-o", str(tum)],
           (0, 1, 2), [log])
    e = work / "own-e"
    e.mkdir()
    (e / "config.yaml").write_text("seed: 3\n")
    (e / "notes.md").write_text("x\n")
    _trial(trials, "run e/config.yaml -o e (a user's folder)", ["run", str(e / "config.yaml"), "-o", str(e),
                                                                "--set", "steps=3"], (1, 2),
           [e / "notes.md", e / "config.yaml"])
    sw = work / "own-sweep"
    sw.mkdir()
    (sw / "sweep.csv").write_text("a user's table\n")
    _trial(trials, "sweep --out DIR over a user's sweep.csv", ["sweep", "configs/sim.yaml", "--seeds", "1", "--jobs",
                                                               "1", "-o", str(sw), "--set", "steps=3"], (1, 2),
           [sw / "sweep.csv"])
    clf = work / "own.clf"
    clf.write_text("".join(f"ODOM {0.1 * i:.1f} 0 0 0 0 0 {0.1 * i:.1f} host {0.1 * i:.1f}\n" for i in range(20)))
    _trial(trials, "import carmen F -o F", ["import", "carmen", str(clf), "-o", str(clf)], (1, 2), [clf])
    return _summary(trials)


PLUGIN = """
import os, sys
from slamcore import Backend, hookimpl
from slamcore.reference import kernel

MODE = os.environ.get("FAULT_MODE", "")


class Faulty(Backend):
    name = "faulty"
    blocks = frozenset({"FB3"})
    host_resident = True

    def compute(self, block, inputs):
        if inputs.step == 5:
            if MODE == "raise":
                raise ValueError("bad")
            if MODE == "exit0":
                sys.exit(0)
            if MODE == "exit3":
                sys.exit(3)
            if MODE == "os_exit":
                os._exit(0)
            if MODE == "print":
                print("a plugin's chatter on stdout")
        out = kernel(self.spec, block)(self.spec, self.state, inputs)
        if inputs.step == 5 and MODE == "int64":  # a field FB3 writes, stored as int64
            self.state.arrays["log_weight"] = self.state["log_weight"].astype("int64")
        return out


@hookimpl
def register_backends(register):
    register(Faulty)
"""


def plugin_faults(work: Path) -> dict:
    """A third-party backend that raises, calls sys.exit or os._exit, prints to stdout or writes a field of the
    wrong dtype at step 5: exit 1 (never 0), one line, summary.json with the error and a whole run.mcap (chatter
    on stdout is not an error: exit 0, and nothing on stdout but the command's own lines)."""
    site = work / "plugin-site"
    site.mkdir()
    (site / "slamcore_faulty.py").write_text(PLUGIN)
    dist = site / "slamcore_faulty-0.1.dist-info"
    dist.mkdir()
    (dist / "METADATA").write_text("Metadata-Version: 2.1\nName: slamcore-faulty\nVersion: 0.1\n")
    (dist / "entry_points.txt").write_text("[slamcore]\nfaulty = slamcore_faulty\n")
    trials: list = []
    for mode in ("raise", "exit0", "exit3", "os_exit", "print", "int64"):
        out = work / f"plugin-{mode}" / "run"
        env = {**os.environ, "FAULT_MODE": mode, "PYTHONPATH": f"{site}{os.pathsep}{os.environ.get('PYTHONPATH', '')}"}
        try:
            r = _cli("run", "configs/sim.yaml", "-o", str(out), "--set", "steps=20", "--set", "backends.FB3=faulty",
                     "--set", "output.sinks.plot=false", "--no-progress", env=env, timeout=120)
            code, err, stdout = r.returncode, r.stderr, r.stdout
        except subprocess.TimeoutExpired:
            code, err, stdout = None, "hung", ""
        want = (0,) if mode == "print" else (1,)
        ok = _clean(code, err, want) and (out / "summary.json").exists()
        if ok and mode != "print":
            s = json.loads((out / "summary.json").read_text())
            ver = _cli("info", "--verify", "--no-config", str(out / "run.mcap"))
            ok = bool(s.get("error")) and "faulty" in err and ver.returncode == 0
        if ok and mode == "print":
            ok = "chatter" not in stdout
        trials.append({"trial": f"backend {mode}", "exit": code, "clean": ok, "line": (_errors(err) or [""])[0][:200]})
    return _summary(trials)


def damaged_inputs(work: Path) -> dict:
    """export, plot, info, eval, recover and bench --from-json on a flipped chunk byte, a bad CRC, a broken
    summary.json, a FIFO, TUM files with zero quaternions, inf or NaN: one line, exit 1 or 2, no hang."""
    trials: list = []
    run = _copy_run(work, "damaged-run")
    log = run / "run.mcap"
    data = bytearray(log.read_bytes())
    flipped = work / "flipped.mcap"
    b = bytearray(data)
    b[len(b) // 2] ^= 0x10
    flipped.write_bytes(bytes(b))
    crc = work / "crc.mcap"
    b = bytearray(data)
    b[-40] ^= 0xFF  # in the footer/summary section: a CRC or an offset
    crc.write_bytes(bytes(b))
    fifo = work / "fifo.mcap"
    os.mkfifo(fifo)
    broken = _copy_run(work, "damaged-summary")
    (broken / "summary.json").write_text('{"steps": 40, "ate_rmse_m": ')
    tums = {}
    for name, row in (("zero-quaternion", "0.1 1 2 0 0 0 0 0"), ("inf", "0.1 inf 2 0 0 0 0 1"),
                      ("nan", "0.1 nan 2 0 0 0 0 1")):
        tums[name] = work / f"{name}.tum"
        tums[name].write_text(f"0.0 0 0 0 0 0 0 1\n{row}\n0.2 1 1 0 0 0 0 1\n")
    for label, path in (("flipped chunk byte", flipped), ("bad CRC", crc), ("FIFO", fifo)):
        for cmd in (["export", str(path), "-o", str(work / f"x-{len(trials)}.tum")],
                    ["info", "--verify", str(path)], ["recover", str(path), "-o", str(work / f"r-{len(trials)}.mcap")]):
            # recover copies what is readable of a damaged log: exit 0 is an answer there, as 1 and 2 are
            _trial(trials, f"{cmd[0]} on a {label}", cmd, (0, 1, 2) if cmd[0] == "recover" and label != "FIFO"
                   else (1, 2), [path], timeout=60)
    _trial(trials, "plot a run with a broken summary.json", ["plot", str(broken)], (1, 2), [broken / "summary.json"])
    _trial(trials, "bench --from-json a FIFO", ["bench", "--from-json", str(fifo), "--plot", str(work / "b.png")],
           (1, 2), [], timeout=60)
    _trial(trials, "bench --from-json a broken summary", ["bench", "--from-json", str(broken / "summary.json"),
                                                          "--plot", str(work / "b.png")], (1, 2), [])
    for name, tum in tums.items():
        _trial(trials, f"eval a TUM file with {name}", ["eval", str(tum), str(run / "groundtruth.tum")], (1, 2), [tum])
        _trial(trials, f"eval against a TUM file with {name}", ["eval", str(run / "trajectory.tum"), str(tum)],
               (1, 2), [tum])
    _trial(trials, "eval a FIFO", ["eval", str(fifo), str(run / "groundtruth.tum")], (1, 2), [], timeout=60)
    return _summary(trials)


def sighup(work: Path, repeats: int) -> dict:
    """SIGHUP (a closed terminal or ssh session) to a run's process group: handled as SIGTERM, exit 130, the
    outputs whole and no OUT.partial left to block the next run."""
    trials = []
    for i in range(repeats):
        out = work / f"hup-{i}" / "run"
        p = _start(out, start_new_session=True)
        tum = out.with_name("run.partial") / "trajectory.tum"
        deadline = time.time() + 120
        while p.poll() is None and time.time() < deadline and \
                (not tum.exists() or len(tum.read_text().splitlines()) < 20 + 37 * i):
            time.sleep(0.02)
        if p.poll() is not None:  # it ended before the signal: not the trial it was meant to be
            trials.append({"trial": "SIGHUP", "exit": p.returncode, "clean": False,
                           "line": "ended before the signal: " + (_errors(p.stderr.read()) or [""])[0][:180]})
            continue
        os.killpg(p.pid, signal.SIGHUP)
        try:
            _, err = p.communicate(timeout=120)
        except subprocess.TimeoutExpired:
            p.kill()
            _, err = p.communicate()
        ok = _clean(p.returncode, err, (130,)) and (out / "summary.json").exists() \
            and not out.with_name("run.partial").exists()
        trials.append({"trial": "SIGHUP", "exit": p.returncode, "clean": ok, "line": (_errors(err) or [""])[0][:200]})
    return _summary(trials)


def property_fuzz(work: Path, scale: float) -> dict:
    """The Hypothesis fuzzer of tests/test_property_fuzz.py, its example counts times `scale`, with a budget of
    60 s times `scale`: one trial per test, clean when the test passes."""
    report = work / "property.json"
    env = {**os.environ, "SLAMCORE_FUZZ_EXAMPLES": str(scale), "SLAMCORE_FUZZ_BUDGET_S": str(60 * scale),
           "SLAMCORE_FUZZ_REPORT": str(report)}
    r = subprocess.run([sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider", "-rf",
                        "tests/test_property_fuzz.py"], cwd=ROOT, capture_output=True, text=True, env=env)
    cases = json.loads(report.read_text()) if report.exists() else {}
    failed = [ln for ln in r.stdout.splitlines() if ln.startswith("FAILED")]
    trials = [{"trial": name, "cases": n, "clean": not any(name in f for f in failed)}
              for name, n in cases.items()] or [{"trial": "pytest", "clean": False, "line": r.stdout[-300:]}]
    return {"tried": sum(t.get("cases", 1) for t in trials), "clean": sum(t.get("cases", 1) for t in trials
                                                                        if t["clean"]),
            "failures": failed[:20], "trials": trials}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--fuzz", type=int, default=3000, help="random bad inputs")
    ap.add_argument("--kills", type=int, default=10, help="SIGKILLs at random step counts")
    ap.add_argument("--repeats", type=int, default=3, help="trials of each signal, worker fault, double run, disk")
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--json", help="save the figures here")
    ap.add_argument("--property", type=float, default=1.0, help="the Hypothesis fuzzer's example counts times this "
                    "(its budget: 60 s times this); 0 leaves it out")
    ap.add_argument("--only", action="append", default=[], metavar="PART",
                    help="run only the parts whose name contains PART (repeatable)")
    args = ap.parse_args()
    rng = random.Random(args.seed)
    parts = {}
    with tempfile.TemporaryDirectory(prefix="slamcore-faults-") as tmp:
        work = Path(tmp)
        for name, part in (("bad inputs (fuzz)", lambda: fuzz(work, args.fuzz)),
                           ("SIGKILL at random steps", lambda: kills(work, args.kills, rng)),
                           ("SIGTERM / Ctrl-C / Ctrl-C twice", lambda: signals(work, args.repeats)),
                           ("cpu_mp worker dead / stalled", lambda: workers(work, args.repeats)),
                           ("two runs into one --out", lambda: same_folder(work, args.repeats)),
                           ("full disk (2 MB file limit)", lambda: full_disk(work, args.repeats)),
                           ("symlinked outputs", lambda: symlinked_outputs(work)),
                           ("writing over its own input", lambda: own_input(work)),
                           ("a plugin raising / exiting", lambda: plugin_faults(work)),
                           ("damaged inputs to commands", lambda: damaged_inputs(work)),
                           ("SIGHUP", lambda: sighup(work, args.repeats)),
                           ("property fuzzer (Hypothesis)", lambda: property_fuzz(work, args.property))):
            if args.only and not any(o in name for o in args.only):
                continue
            if name.startswith("property") and not args.property:
                continue
            t0 = time.perf_counter()
            parts[name] = part()
            parts[name]["seconds"] = round(time.perf_counter() - t0, 1)
            print(f"{name}: {parts[name]['clean']}/{parts[name]['tried']} clean ({parts[name]['seconds']} s)",
                  flush=True)
    print()
    print(f"| {'fault':<34}| tried | clean | figures |")
    print(f"|{'-' * 35}|------:|------:|---|")
    for name, p in parts.items():
        extra = ""
        if "kinds" in p:
            extra = ", ".join(f"{k} {v['tried']} (exit {', '.join(f'{c}: {n}' for c, n in sorted(v['exit'].items()))})"
                              for k, v in p["kinds"].items())
        elif "messages_recovered" in p:
            extra = f"{p['messages_recovered']} messages recovered; every recovered log replays"
        elif name.startswith("cpu_mp"):
            for fault in ("dead", "stalled"):
                secs = sorted(t["seconds_to_fail"] for t in p["trials"] if t["fault"] == fault)
                extra += f"{fault}: failed in {secs[len(secs) // 2]:.2f} s (median); "
        elif "trials" in p and p["trials"] and "trial" in p["trials"][0]:
            extra = "; ".join(f"not clean: {t['trial']} (exit {t.get('exit')}: {t.get('line', '')[:80]})"
                              for t in p["trials"] if not t["clean"]) or "all clean"
        print(f"| {name:<34}| {p['tried']:>5} | {p['clean']:>5} | {extra.rstrip('; ')} |")
    record = {"date": time.strftime("%Y-%m-%d"), "machine": os.uname().nodename, "cores": os.cpu_count(),
              "command": " ".join(["python", "benchmarks/faults.py", *sys.argv[1:]]), "parts": parts}
    if args.json:
        Path(args.json).write_text(json.dumps(record, indent=1) + "\n")
        print(f"\nfigures saved to {args.json}")
    return 0 if all(p["clean"] == p["tried"] for p in parts.values()) else 1


if __name__ == "__main__":
    sys.exit(main())
