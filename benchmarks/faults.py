"""The fault tests of docs/reliability.md, in one run: random bad inputs, SIGKILL at random times, signals, dead and
stalled cpu_mp workers, two runs into one folder and a full disk. Prints one table and saves the figures as JSON.

    python benchmarks/faults.py [--fuzz 3000] [--kills 10] [--json benchmarks/results/faults-DATE.json]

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
LONG = ["--set", "source.steps=100000", "--set", "output.plot=false", "--set", "output.mcap_chunk_kib=64",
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
        rep = _cli("replay", str(fixed), "-o", str(out.with_name("replayed")), "--set", "output.plot=false",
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
                trials.append({"backend": backend, "signal": name, "exit": p.returncode, "clean": ok})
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


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--fuzz", type=int, default=3000, help="random bad inputs")
    ap.add_argument("--kills", type=int, default=10, help="SIGKILLs at random step counts")
    ap.add_argument("--repeats", type=int, default=3, help="trials of each signal, worker fault, double run, disk")
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--json", help="save the figures here")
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
                           ("full disk (2 MB file limit)", lambda: full_disk(work, args.repeats))):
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
        print(f"| {name:<34}| {p['tried']:>5} | {p['clean']:>5} | {extra.rstrip('; ')} |")
    record = {"date": time.strftime("%Y-%m-%d"), "machine": os.uname().nodename, "cores": os.cpu_count(),
              "command": " ".join(["python", "benchmarks/faults.py", *sys.argv[1:]]), "parts": parts}
    if args.json:
        Path(args.json).write_text(json.dumps(record, indent=1) + "\n")
        print(f"\nfigures saved to {args.json}")
    return 0 if all(p["clean"] == p["tried"] for p in parts.values()) else 1


if __name__ == "__main__":
    sys.exit(main())
