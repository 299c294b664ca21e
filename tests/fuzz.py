"""Seeded random mutations of what users hand slamcore (configs, TUM files, dataset files, MCAP logs), each run
through the command line in this process, and the rule every one must keep: exit 0, 1 or 2, at most one error
line, no traceback, and no output folder left half-written (`slamcore.outdir`).

`tests/test_fuzz.py` runs a few hundred in CI; `benchmarks/faults.py` runs more and reports the figures of
docs/reliability.md.
"""

from __future__ import annotations

import contextlib
import io
import random
import signal
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
TOKENS = ["nan", ".nan", ".inf", "-.inf", "-1", "0", "1", "2", "0.5", "1e12", "1e308", "true", "null", "[]", "{}",
          "[1, 2]", "x", "'x'", "&a 1", "*a", "!!python/name:os.system", "~", "- 1", ": :", "{a: 1", "]", "\"",
          "\t", "\x00", "\xff", "é"]


@dataclass
class Case:
    kind: str  # config, tum, carmen, mcap
    seed: int
    mutation: str
    argv: list[str]
    out: Path | None


@dataclass
class Outcome:
    case: Case
    code: int | None
    stderr: str
    problem: str | None  # None when the rule held
    seconds: float


def mutate_text(text: str, rng: random.Random) -> tuple[str, str]:
    """One random edit of a text file's lines: a token for a value, a line dropped, doubled, cut or moved."""
    lines = text.splitlines() or [""]
    i = rng.randrange(len(lines))
    how = rng.choice(["value", "value", "value", "drop", "double", "cut", "swap", "indent", "bytes"])
    line = lines[i]
    if how == "value":
        tok = rng.choice(TOKENS)
        if ":" in line:
            key = line.split(":", 1)[0]
            lines[i] = f"{key}: {tok}"
        else:
            parts = line.split() or [""]
            parts[rng.randrange(len(parts))] = tok
            lines[i] = " ".join(parts)
    elif how == "drop":
        del lines[i]
    elif how == "double":
        lines.insert(i, line)
    elif how == "cut":
        lines[i] = line[: rng.randrange(len(line) + 1)]
        lines = lines[: i + 1]
    elif how == "swap":
        j = rng.randrange(len(lines))
        lines[i], lines[j] = lines[j], lines[i]
    elif how == "indent":
        lines[i] = " " * rng.randrange(1, 5) + line
    else:
        pos = rng.randrange(len(line) + 1)
        lines[i] = line[:pos] + "".join(chr(rng.randrange(256)) for _ in range(rng.randrange(1, 4))) + line[pos:]
    return "\n".join(lines) + "\n", f"{how} at line {i + 1}"


def mutate_bytes(data: bytes, rng: random.Random) -> tuple[bytes, str]:
    """One random edit of a binary file: bits flipped, a cut, a span zeroed or repeated."""
    how = rng.choice(["flip", "flip", "cut", "zero", "repeat"])
    pos = rng.randrange(len(data))
    if how == "flip":
        b = bytearray(data)
        for _ in range(rng.randrange(1, 4)):
            b[rng.randrange(len(b))] ^= 1 << rng.randrange(8)
        return bytes(b), f"{how} near byte {pos}"
    if how == "cut":
        return data[:pos], f"cut at byte {pos}"
    n = rng.randrange(1, 64)
    if how == "zero":
        return data[:pos] + bytes(n) + data[pos + n:], f"{n} bytes zeroed at {pos}"
    return data[:pos] + data[pos:pos + n] * 2 + data[pos + n:], f"{n} bytes repeated at {pos}"


def _carmen(lines: int = 200) -> str:
    rows = []
    for i in range(lines):
        t = f"{0.1 * i:.1f}"
        ranges = " ".join(f"{2 + (i + k) % 5 * 0.5:.2f}" for k in range(9))
        rows.append(f"FLASER 9 {ranges} {0.05 * i:.3f} 0 0 {0.05 * i:.3f} 0 0 {t} host {t}")
    return "\n".join(rows) + "\n"


class Fuzzer:
    """The seeded cases over the inputs in `work` (built once: a short simulator run gives the TUM file and log)."""

    def __init__(self, work: Path):
        self.work = work
        work.mkdir(parents=True, exist_ok=True)
        self.config = (ROOT / "configs" / "sim.yaml").read_text()
        base = work / "base"
        if not (base / "run.mcap").exists():
            code, err = invoke(["run", str(ROOT / "configs/sim.yaml"), "-o", str(base), "--set", "steps=40",
                                "--set", "output.sinks.plot=false", "--set", "output.sinks.mcap.chunk_kib=4",
                                "--no-progress"])
            assert code == 0, err
        self.tum = (base / "trajectory.tum").read_text()
        self.truth = base / "groundtruth.tum"
        self.mcap = (base / "run.mcap").read_bytes()
        self.carmen = _carmen()

    def case(self, seed: int) -> Case:
        rng = random.Random(seed)
        kind = ("config", "config", "tum", "carmen", "mcap", "mcap")[seed % 6]
        d = self.work / f"case-{seed}"
        d.mkdir(parents=True, exist_ok=True)
        out = d / "out"
        quick = ["--set", "steps=5", "--set", "output.sinks.plot=false", "--no-progress", "-o", str(out)]
        if kind == "config":
            text, how = mutate_text(self.config, rng)
            path = d / "c.yaml"
            path.write_bytes(text.encode("utf-8", "surrogateescape"))
            return Case(kind, seed, how, ["run", str(path), *quick], out)
        if kind == "tum":
            text, how = mutate_text(self.tum, rng)
            path = d / "t.tum"
            path.write_bytes(text.encode("utf-8", "surrogateescape"))
            args = [str(path), str(self.truth)] if rng.random() < 0.5 else [str(self.truth), str(path)]
            return Case(kind, seed, how, ["eval", *args], None)
        if kind == "carmen":
            text, how = mutate_text(self.carmen, rng)
            path = d / "log.clf"
            path.write_bytes(text.encode("utf-8", "surrogateescape"))
            return Case(kind, seed, how, ["run", "/dev/null", "--set", "source.kind=carmen", "--set",
                                          f"source.path={path}", "--set", "filter.association.method=ml", *quick],
                        out)  # a laser log's features carry no ids
        data, how = mutate_bytes(self.mcap, rng)
        path = d / "run.mcap"
        path.write_bytes(data)
        if rng.random() < 0.3:
            return Case(kind, seed, how, ["info", "--verify", "--no-config", str(path)], None)
        return Case(kind, seed, how, ["replay", str(path), *quick], out)

    def cases(self, seeds: range) -> Iterator[Case]:
        for seed in seeds:
            yield self.case(seed)


def wait_for_steps(out: Path, steps: int = 20, timeout: float = 120) -> None:
    """Wait until a run into `out` has written `steps` poses (into its .partial folder, where it writes)."""
    tum = out.with_name(out.name + ".partial") / "trajectory.tum"
    deadline = time.time() + timeout
    while time.time() < deadline and (not tum.exists() or len(tum.read_text().splitlines()) < steps):
        time.sleep(0.02)
    assert tum.exists(), f"the run into {out} did not start"


def invoke(argv: list[str]) -> tuple[int | None, str]:
    """`slamcore ARGV` in this process: its exit code and stderr (signal handlers restored after)."""
    from slamcore.cli import main
    from slamcore.signals import STOP_SIGNALS

    saved = {s: signal.getsignal(s) for s in STOP_SIGNALS}
    err, out = io.StringIO(), io.StringIO()
    try:
        with contextlib.redirect_stderr(err), contextlib.redirect_stdout(out):
            try:
                code = main(argv)
            except SystemExit as exc:  # argparse
                code = exc.code if isinstance(exc.code, int) else 2
    finally:
        for s, h in saved.items():
            signal.signal(s, h)
    return code, err.getvalue()


def check(case: Case, code: int | None, stderr: str) -> str | None:
    """What broke the rule, or None."""
    if "Traceback" in stderr:
        return "a traceback"
    if code not in (0, 1, 2):
        return f"exit code {code}"
    errors = [ln for ln in stderr.splitlines() if ln.strip() and not ln.startswith("slamcore: warning:")]
    if len(errors) > 1:
        return f"{len(errors)} error lines"
    if code != 0 and not errors:
        return f"exit {code} without a line saying why"
    if case.out is not None:
        partial = case.out.with_name(case.out.name + ".partial")
        if partial.exists():
            return "a .partial folder left behind"
        if case.out.exists() and not (case.out / "summary.json").exists():
            return "an output folder without summary.json"
    return None


def run_cases(fuzzer: Fuzzer, seeds: range, budget_s: float,
              on_outcome: Callable[[Outcome], None] | None = None) -> list[Outcome]:
    """Run the cases of `seeds` in order until `budget_s` has passed (whole cases only)."""
    import traceback

    outcomes = []
    start = time.perf_counter()
    for case in fuzzer.cases(seeds):
        if time.perf_counter() - start > budget_s:
            break
        t0 = time.perf_counter()
        try:
            code, stderr = invoke(case.argv)
        except Exception:  # an exception main() let through: a bug
            code, stderr = None, "Traceback:\n" + traceback.format_exc()
        o = Outcome(case, code, stderr, check(case, code, stderr), time.perf_counter() - t0)
        outcomes.append(o)
        if on_outcome:
            on_outcome(o)
    return outcomes
