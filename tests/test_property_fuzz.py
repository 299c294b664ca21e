"""Issue 27, rule 10: a property-based fuzzer (Hypothesis) over every subcommand's arguments and every file format
slamcore reads (YAML configs, TUM trajectories, CARMEN logs, UTIAS and vehicle folders, MCAP logs).

Every case runs the command line in this process (`fuzz.invoke`) inside a folder of its own, on copies of the
inputs, and must keep the boundary's rule: exit 0, 1, 2 (or 130), at most one error line, no traceback, no
half-written output (`.partial` left behind, an output folder without summary.json), no input file changed, and
no Python warning on the terminal (but those of OPEN_WARNINGS, doors left to their owners).

Reproducible and bounded for CI: `derandomize=True` and `database=None` (the same examples on every machine, no
state between runs), no shrinking (the first failing example is reported as drawn), and a wall-clock budget
(FUZZ_BUDGET_S, default 35 s, a fifth for each test; `SLAMCORE_FUZZ_BUDGET_S` changes it): once a test's share is
spent, its remaining examples are skipped. `SLAMCORE_FUZZ_EXAMPLES` multiplies the example counts (a longer
hunt: `benchmarks/faults.py --property`).

Doors left out until their owners' fixes land (see the report of issue 27): `sweep --ray` (starts a cluster),
`--debug` (shows tracebacks by design), the OpenCL and OpenGL backends (device selection), `import sim-camera`
(renders with OpenGL).
"""

from __future__ import annotations

import json
import os
import shutil
import time
import warnings
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pytest
import yaml
from fuzz import TOKENS, Case, _carmen, check, invoke
from hypothesis import HealthCheck, Phase, given, settings
from hypothesis import strategies as st

ROOT = Path(__file__).resolve().parents[1]
FUZZ_BUDGET_S = float(os.environ.get("SLAMCORE_FUZZ_BUDGET_S", "35"))
SCALE = float(os.environ.get("SLAMCORE_FUZZ_EXAMPLES", "1"))
QUICK = ["--set", "steps=3", "--set", "output.sinks.plot=false", "--no-progress"]


def examples(n: int) -> int:
    return max(1, int(n * SCALE))


def fuzz_settings(n: int) -> settings:
    return settings(max_examples=examples(n), deadline=None, derandomize=True, database=None,
                    phases=[Phase.explicit, Phase.generate], print_blob=False,
                    suppress_health_check=list(HealthCheck))


class Budget:
    """A test's wall clock: `spent()` once `seconds` have passed since its first case. The examples are still
    drawn after that (Hypothesis needs every example to draw alike), only not run. A failing case turns the budget
    off, so Hypothesis can replay it."""

    def __init__(self, seconds: float):
        self.seconds = seconds
        self.start: float | None = None
        self.failing = False
        self.cases = 0

    def spent(self) -> bool:
        if self.start is None:
            self.start = time.perf_counter()
        return not self.failing and time.perf_counter() - self.start > self.seconds


TESTS = ("arguments", "config", "tum", "dataset", "mcap")  # in the names of the tests
BUDGETS = {name: Budget(FUZZ_BUDGET_S / len(TESTS)) for name in TESTS}  # a share each, so each test runs cases


# --- the inputs, built once ------------------------------------------------------------------------------------


def _write(path: Path, rows, header: str = "") -> None:
    np.savetxt(path, np.atleast_2d(np.asarray(rows, float)), fmt="%.17g", header=header)


def _sim_drive(steps: int = 60) -> tuple[list, np.ndarray, np.ndarray]:
    from slamcore.config import load_config
    from slamcore.session import open_source

    sim = open_source(load_config(None, [f"source.steps={steps}"]))
    return list(sim.steps()), np.asarray(sim.initial_pose(), float), np.asarray(sim.landmarks(), float)


def _utias(folder: Path, drive, start: np.ndarray, landmarks: np.ndarray) -> None:
    """A small MRCLAM-style folder from the simulator's drive: robot 1's odometry, measurements, ground truth;
    the barcodes and the landmarks' ground truth (subjects 6.. are landmarks, barcodes 100..)."""
    folder.mkdir()
    t0 = 1248444175.0
    truth = np.array([[t0 + s.t, *s.truth] for s in drive])
    path = np.vstack([[t0, *start], truth])
    dt, d = np.diff(path[:, 0]), np.diff(path[:, 1:], axis=0)
    v, w = np.hypot(d[:, 0], d[:, 1]) / dt, np.arctan2(np.sin(d[:, 2]), np.cos(d[:, 2])) / dt
    _write(folder / "Robot1_Odometry.dat", np.column_stack([path[:-1, 0], v, w]), "Time v w")
    meas = [(t0 + s.t, 100 + int(i), z[0], z[1]) for s in drive for z, i in zip(s.z, s.ids, strict=True)]
    _write(folder / "Robot1_Measurement.dat", meas, "Time Subject range bearing")
    _write(folder / "Robot1_Groundtruth.dat", truth, "Time x y orientation")
    barcodes = [(k, b) for k, b in zip(range(1, 6), (5, 14, 41, 32, 23), strict=True)]
    barcodes += [(6 + k, 100 + k) for k in range(len(landmarks))]
    _write(folder / "Barcodes.dat", barcodes, "Subject Barcode")
    _write(folder / "Landmark_Groundtruth.dat",
           [(6 + k, x, y, 1e-4, 1e-4) for k, (x, y) in enumerate(landmarks)], "Subject x y sx sy")


def _vehicle(folder: Path, drive, start: np.ndarray, landmarks: np.ndarray) -> None:
    """A vehicle log folder (slamcore.sources.vehicle) from the simulator's drive: unicycle odometry, detections,
    the true path as GPS and the landmarks as the survey."""
    folder.mkdir()
    truth = np.array([[s.t, *s.truth] for s in drive])
    path = np.vstack([[0.0, *start], truth])
    dt, d = np.diff(path[:, 0]), np.diff(path[:, 1:], axis=0)
    v, w = np.hypot(d[:, 0], d[:, 1]) / dt, np.arctan2(np.sin(d[:, 2]), np.cos(d[:, 2])) / dt
    _write(folder / "odometry.txt", np.column_stack([path[:-1, 0], v, w]))
    _write(folder / "detections.txt", [(s.t, z[0], z[1]) for s in drive for z in s.z])
    _write(folder / "gps.txt", truth[:, :3])
    _write(folder / "landmarks.txt", landmarks)


@dataclass
class Inputs:
    """Valid inputs of every format, in `root`; each case copies what it uses into its own folder."""

    root: Path
    files: dict[str, Path] = field(default_factory=dict)  # name -> a file or folder under root

    def copy(self, name: str, into: Path) -> Path:
        src = self.files[name]
        dst = into / src.name
        if src.is_dir():
            shutil.copytree(src, dst)
        else:
            shutil.copyfile(src, dst)
        return dst


@pytest.fixture(scope="module")
def inputs(tmp_path_factory) -> Inputs:
    root = tmp_path_factory.mktemp("property_fuzz")
    base = root / "base"
    code, err = invoke(["run", str(ROOT / "configs" / "sim.yaml"), "-o", str(base), "--set", "steps=40", "--set",
                        "output.sinks.plot=false", "--set", "output.sinks.mcap.chunk_kib=4", "--no-progress"])
    assert code == 0, err
    made = Inputs(root)
    made.files.update({"run": base, "mcap": base / "run.mcap", "tum": base / "trajectory.tum",
                       "truth": base / "groundtruth.tum", "summary": base / "summary.json"})
    (root / "sim.yaml").write_text((ROOT / "configs" / "sim.yaml").read_text())
    (root / "log.clf").write_text(_carmen(60))
    made.files.update({"config": root / "sim.yaml", "carmen": root / "log.clf"})
    drive, start, landmarks = _sim_drive()
    _utias(root / "MRCLAM", drive, start, landmarks)
    _vehicle(root / "car", drive, start, landmarks)
    cfg = yaml.safe_load((ROOT / "configs" / "sim.yaml").read_text())
    cfg["source"] = {"kind": "vehicle", "align_gps": False, "gps_max_excess_m": None}
    cfg["motion"] = {"model": "unicycle", "noise_abs": [0.05, 0.03], "noise_rel": [0.05, 0.0]}
    cfg["filter"]["association"]["method"] = "ml"
    (root / "car.yaml").write_text(yaml.safe_dump(cfg))
    made.files.update({"utias": root / "MRCLAM", "vehicle": root / "car", "utias_config": ROOT / "configs" /
                       "utias.yaml", "vehicle_config": root / "car.yaml"})
    (root / "empty").write_text("")
    made.files["empty"] = root / "empty"
    for kind, extra in (("utias", []), ("vehicle", [])):  # the folders run as they are
        code, err = invoke(["run", str(made.files[f"{kind}_config"]), "--set",
                            f"source.path={made.files[kind]}", *QUICK, *extra])
        assert code == 0, (kind, err)
    return made


# Doors found open by this fuzzer and left to their owners (issue 27's report): the warning is not counted
# against the case until the fix lands; everything else about the case still is.
OPEN_WARNINGS: dict[str, str] = {}  # a phrase of the warning -> whose door it is (none open now)


# --- one case, the rule it keeps ---------------------------------------------------------------------------------

_counter = iter(range(10**9))


def case_dir(inputs: Inputs) -> Path:
    d = inputs.root / "cases" / f"c{next(_counter)}"
    d.mkdir(parents=True)
    return d


def snapshot(folder: Path) -> dict[Path, bytes]:
    return {p: p.read_bytes() for p in folder.rglob("*") if p.is_file() and not p.is_symlink()}


def outputs_of(argv: list[str]) -> list[Path]:
    """The paths a command line names as outputs (-o/--out/--output, bench's --json and --plot; `plot RUN`
    without -o writes its figures into RUN, and RUN's mark lists them)."""
    named = []
    for flag, value in zip(argv, argv[1:], strict=False):
        if flag in ("-o", "--out", "--output", "--plot") or (flag == "--json" and argv[0] == "bench"):
            named.append(Path(value))
    if argv[0] == "plot" and not named:
        named += [Path(a) for a in argv[1:] if not a.startswith("-")][-1:]
    return named


def run_case(budget: Budget, kind: str, argv: list[str], where: Path) -> None:
    """Run `slamcore ARGV` in this process and assert the boundary's rule (module docstring)."""
    if budget.spent():
        return
    budget.cases += 1
    before = snapshot(where)
    outs = outputs_of(argv)
    # a run's output folder, when this run would make it (a path that is there already is refused or replaced)
    run_out = next((o for o in outs if argv[0] in ("run", "replay") and not o.exists()), None)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        code, stderr = invoke(argv)
    problem = check(Case(kind, 0, "", argv, run_out), 0 if code == 130 else code, stderr)
    shown = [w for w in caught if not issubclass(w.category, RuntimeWarning | DeprecationWarning)
             and not any(k in str(w.message) for k in OPEN_WARNINGS)]
    if problem is None and shown:  # Python's own two-line warning would reach the user's terminal
        problem = f"a Python warning: {shown[0].category.__name__}: {shown[0].message} ({shown[0].filename})"
    if problem is None:
        left = sorted(str(p.relative_to(where)) for p in where.rglob("*") if p.name.endswith(".partial"))
        if left:
            problem = f"left behind: {', '.join(left)}"
    if problem is None:
        for p, data in before.items():
            if p.exists() and p.read_bytes() != data and p not in outs and not any(o in p.parents for o in outs):
                problem = f"an input changed: {p.relative_to(where)}"
                break
    if problem is not None:
        budget.failing = True
        raise AssertionError(f"slamcore {' '.join(argv)}: {problem} (exit {code}); stderr: {stderr.strip()[-600:]}")


# --- every subcommand's arguments ----------------------------------------------------------------------------------

NUMBERS = ["0", "-1", "1", "2", "3", "nan", "inf", "-inf", "1e308", "0.5", "x", "", "2,3", "1e-300", "007"]
KEYS = ["steps", "seed", "filter.particles", "filter.map_capacity", "source.steps", "source.landmarks",
        "measurement.sigma_range", "measurement.max_range", "motion.noise_rel", "filter.association.method",
        "source.kind", "source.path", "sensor.kind", "backends.default", "backends.FB3", "output.sinks.mcap",
        "output.best_path", "filter.resampling.threshold", "filter.existence_initial", "source.hide_ids", "x.y"]
VALUES = ["0", "1", "-1", "3", "1e12", "nan", ".inf", "true", "null", "[]", "{}", "[1, 2]", "x", "ml", "known",
          "numpy", "sim", "none", "'1'", "1e-30", "2147483648", ""]


def _set_value():
    return st.one_of(st.sampled_from(["=", "x", "steps", "a.b.c=1", ".=1", "steps==3"]),
                     st.builds(lambda k, v: f"{k}={v}", st.sampled_from(KEYS), st.sampled_from(VALUES)))


def value_for(dest: str, command: str, paths: dict[str, list[Path]], outs: list[Path]):
    """A strategy for the value of option or positional `dest` of `command`."""
    infiles = st.sampled_from(paths["in"])
    pools = {
        "set": _set_value(),
        "grid": st.sampled_from(["seed=1,2", "filter.particles=10,20", "x=1", "=", "steps", "seed="]),
        "seeds": st.sampled_from(["1", "1-2", "0", "3-1", "x", "1,1", "", "2,x", "-1"]),
        "jobs": st.sampled_from(["1", "2", "0", "-1", "x"]),
        "kind": st.sampled_from(["utias", "vehicle", "carmen", "victoria-park", "kitti", "x", "", "sim"]),
        "backend": st.sampled_from(["numpy", "cpu_mp", "x", "", "sim"]),
        "backends": st.sampled_from(["numpy", "cpu_mp", "numpy,cpu_mp", "x", "", ","]),
        "baseline": st.sampled_from(["numpy", "cpu_mp", "x"]),
        "point": st.sampled_from(["0,0", "1,2", "x", "1", "nan,0", "1e308,1e308", ","]),
        "mode": st.sampled_from(["compute", "fragment", "x", ""]),
        "option": st.sampled_from(["mode=compute", "x=1", "=", "workers=2", "workers=0", "stall_s=1e10"]),
        "topic": st.sampled_from(["/slam/pose", "/ground_truth/pose", "/odometry", "/x", "", "/slam/particles"]),
        "metric": st.sampled_from(["ate_rmse_m", "map_rmse_m", "x", ""]),
        "robot": st.sampled_from(["1", "2", "0", "6", "x"]),
        "particles": st.sampled_from(["8", "16", "0", "-1", "x", "8,16", "1e308", ""]),
        "steps": st.sampled_from(["1", "3", "0", "-1", "x", "1e308"]),
        "repeats": st.sampled_from(["1", "0", "-1", "x"]),
    }
    if dest in ("out", "output", "plot") or (dest == "json" and command == "bench"):
        return st.sampled_from(outs)
    if dest in pools:
        return pools[dest]
    if dest in ("config", "configs", "estimate", "groundtruth", "log", "file", "run", "path", "relations",
                "from_json"):
        return infiles
    return st.one_of(st.sampled_from(NUMBERS), st.text(max_size=6))


LEFT_OUT = {"debug", "ray", "help"}  # module docstring
PREFIX = {"bench": ["--steps", "3", "--repeats", "1", "--particles", "16"], "conformance": ["--particles", "8"]}
SUFFIX = {"run": QUICK, "replay": QUICK, "sweep": ["--set", "steps=3", "--set", "output.sinks.plot=false"],
          "import": ["--set", "steps=3"]}


def _commands():
    from slamcore.cli import build_parser

    sub = next(a for a in build_parser()._actions if a.dest == "command")
    return sub.choices


@st.composite
def command_line(draw, inputs: Inputs, where: Path) -> list[str]:
    parsers = _commands()
    weighted = [c for c in parsers for _ in range(1 if c == "sweep" else 3)]
    command = draw(st.sampled_from(weighted))
    parser = parsers[command]
    copies = [inputs.copy(n, where) for n in ("config", "mcap", "tum", "truth", "carmen", "summary", "run",
                                              "utias", "vehicle", "empty")]
    paths = {"in": [*copies, where / "missing.yaml", where, Path("/dev/null"), where / "run" / "run.mcap"]}
    outs = [where / "o", where / "o.tum", where / "o.mcap", where / "o.png", where / "o.json", where / "deep/er/o",
            where, *copies[:4]]
    argv = [command, *PREFIX.get(command, [])]
    for action in parser._actions:
        dest = action.dest
        if dest in LEFT_OUT or dest == "version":
            continue
        if not action.option_strings:  # a positional
            if action.nargs == "?" and draw(st.booleans()):
                continue
            count = draw(st.integers(1, 2)) if action.nargs == "+" else 1
            argv += [str(draw(value_for(dest, command, paths, outs))) for _ in range(count)]
            continue
        if draw(st.integers(0, 3)) != 0 and not (action.required and draw(st.booleans())):
            continue  # most options are left out; a required one mostly given
        flag = draw(st.sampled_from(action.option_strings))
        if action.nargs == 0:
            argv.append(flag)
        else:
            argv += [flag, str(draw(value_for(dest, command, paths, outs)))]
    return [*argv, *SUFFIX.get(command, [])]


@given(data=st.data())
@fuzz_settings(500)
def test_every_command_with_drawn_arguments(inputs, data):
    where = case_dir(inputs)
    argv = data.draw(command_line(inputs, where), label="argv")
    run_case(BUDGETS["arguments"], "arguments", argv, where)


# --- every file format ---------------------------------------------------------------------------------------------

FIELD = st.one_of(st.sampled_from(TOKENS), st.sampled_from(NUMBERS), st.text(max_size=5),
                  st.floats().map(repr), st.integers(-2**70, 2**70).map(str))


@st.composite
def edited_text(draw, text: str) -> bytes:
    """1 to 3 edits of a text file's lines, Hypothesis choosing where and what: a field replaced, a line dropped,
    doubled, cut (and the file with it), moved or indented, raw bytes inserted, a line of fields appended."""
    lines = text.splitlines() or [""]
    for _ in range(draw(st.integers(1, 3))):
        i = draw(st.integers(0, len(lines) - 1))
        how = draw(st.sampled_from(["field", "field", "field", "drop", "double", "cut", "swap", "indent", "bytes",
                                    "append"]))
        line = lines[i]
        if how == "field":
            if ":" in line and not line.lstrip().startswith("#"):
                lines[i] = f"{line.split(':', 1)[0]}: {draw(FIELD)}"
            else:
                parts = line.split() or [""]
                parts[draw(st.integers(0, len(parts) - 1))] = draw(FIELD)
                lines[i] = " ".join(parts)
        elif how == "drop" and len(lines) > 1:
            del lines[i]
        elif how == "double":
            lines.insert(i, line)
        elif how == "cut":
            lines[i] = line[: draw(st.integers(0, len(line)))]
            lines = lines[: i + 1]
        elif how == "swap":
            j = draw(st.integers(0, len(lines) - 1))
            lines[i], lines[j] = lines[j], lines[i]
        elif how == "indent":
            lines[i] = " " * draw(st.integers(1, 4)) + line
        elif how == "bytes":
            pos = draw(st.integers(0, len(line)))
            raw = draw(st.binary(min_size=1, max_size=3)).decode("utf-8", "surrogateescape")
            lines[i] = line[:pos] + raw + line[pos:]
        else:
            lines.append(" ".join(draw(st.lists(FIELD, min_size=1, max_size=9))))
    return ("\n".join(lines) + "\n").encode("utf-8", "surrogateescape")


@st.composite
def edited_bytes(draw, data: bytes) -> bytes:
    """1 to 3 edits of a binary file: bits flipped, a cut, a span zeroed, repeated or replaced by drawn bytes."""
    b = bytearray(data)
    for _ in range(draw(st.integers(1, 3))):
        if not b:
            break
        pos = draw(st.integers(0, len(b) - 1))
        how = draw(st.sampled_from(["flip", "flip", "cut", "zero", "repeat", "replace"]))
        n = draw(st.integers(1, 64))
        if how == "flip":
            b[pos] ^= 1 << draw(st.integers(0, 7))
        elif how == "cut":
            del b[pos:]
        elif how == "zero":
            b[pos:pos + n] = bytes(len(b[pos:pos + n]))
        elif how == "repeat":
            b[pos:pos] = b[pos:pos + n]
        else:
            b[pos:pos + n] = draw(st.binary(min_size=1, max_size=n))
    return bytes(b)


CONFIG_VALUES = st.one_of(st.none(), st.booleans(), st.integers(-5, 200), st.sampled_from([2**31, 2**63, 10**30]),
                          st.floats(allow_nan=True, allow_infinity=True), st.text(max_size=6),
                          st.lists(st.floats(-10, 10) | st.integers(-3, 3), max_size=4),
                          st.dictionaries(st.text(max_size=4), st.integers(0, 3), max_size=2))


@st.composite
def config_document(draw, text: str) -> bytes:
    """A config: sim.yaml's text edited line by line, or its mapping with keys set to drawn values."""
    if draw(st.booleans()):
        return draw(edited_text(text))
    data = yaml.safe_load(text)
    for key in draw(st.lists(st.sampled_from([k for k in KEYS if k != "source.path"]), min_size=1, max_size=4)):
        node = data
        *parents, last = key.split(".")
        for part in parents:
            node = node.setdefault(part, {}) if isinstance(node.get(part), dict | None) else {}
        node[last] = draw(CONFIG_VALUES)
    return yaml.safe_dump(data, allow_unicode=True).encode()


@given(data=st.data())
@fuzz_settings(200)
def test_yaml_configs(inputs, data):
    where = case_dir(inputs)
    doc = data.draw(config_document(inputs.files["config"].read_text()), label="config")
    (where / "c.yaml").write_bytes(doc)
    command = data.draw(st.sampled_from(["run", "run", "import", "bench"]), label="command")
    if command == "run":
        argv = ["run", str(where / "c.yaml"), "-o", str(where / "out"), *QUICK]
    elif command == "import":
        argv = ["import", "utias", str(inputs.copy("utias", where)), "--config", str(where / "c.yaml"), "-o",
                str(where / "o.mcap")]
    else:
        argv = ["bench", "--config", str(where / "c.yaml"), "--steps", "2", "--repeats", "1", "--particles", "8"]
    run_case(BUDGETS["config"], "config", argv, where)


@given(data=st.data())
@fuzz_settings(150)
def test_tum_trajectories(inputs, data):
    where = case_dir(inputs)
    est, truth = inputs.copy("tum", where), inputs.copy("truth", where)
    target = data.draw(st.sampled_from([est, truth]), label="damaged")
    target.write_bytes(data.draw(edited_text(target.read_text()), label="tum"))
    flags = data.draw(st.lists(st.sampled_from([["--align"], ["--interpolate"], ["--json"], ["--delta", "5"],
                                                ["--max-dt", "1"], ["--point", "0.5,0"], ["--relations", str(est)]]),
                               max_size=3), label="flags")
    run_case(BUDGETS["tum"], "tum", ["eval", str(est), str(truth), *sum(flags, [])], where)


@given(data=st.data())
@fuzz_settings(200)
def test_dataset_files(inputs, data):
    """CARMEN logs, UTIAS folders and vehicle folders, one file edited, through run and import."""
    where = case_dir(inputs)
    kind = data.draw(st.sampled_from(["carmen", "utias", "vehicle"]), label="kind")
    path = inputs.copy(kind, where)
    target = path if path.is_file() else data.draw(st.sampled_from(sorted(path.iterdir())), label="file")
    target.write_bytes(data.draw(edited_text(target.read_text()), label="text"))
    config = {"carmen": "/dev/null", "utias": str(inputs.files["utias_config"]),
              "vehicle": str(inputs.files["vehicle_config"])}[kind]
    ml = ["--set", "filter.association.method=ml"] if kind == "carmen" else []  # a laser's features carry no ids
    if data.draw(st.booleans(), label="import"):
        argv = ["import", kind, str(path), "-o", str(where / "o.mcap"), "--set", "steps=3", "--config", config, *ml]
    else:
        argv = ["run", config, "--set", f"source.kind={kind}", "--set", f"source.path={path}", "-o",
                str(where / "out"), *QUICK, *ml]
    run_case(BUDGETS["dataset"], kind, argv, where)


@given(data=st.data())
@fuzz_settings(200)
def test_mcap_logs_and_run_folders(inputs, data):
    """A damaged run.mcap (or summary.json) through replay, info, export, recover and plot."""
    where = case_dir(inputs)
    run = inputs.copy("run", where)
    log = run / "run.mcap"
    if data.draw(st.integers(0, 4), label="summary?") == 0:
        target = run / "summary.json"
        target.write_bytes(data.draw(edited_text(json.dumps(json.loads(target.read_text()), indent=1)), label="json"))
    else:
        target = log
        log.write_bytes(data.draw(edited_bytes(log.read_bytes()), label="mcap"))
    command = data.draw(st.sampled_from(["replay", "info", "info", "export", "recover", "plot"]), label="command")
    argv = {"replay": ["replay", str(log), "-o", str(where / "out"), *QUICK],
            "info": ["info", "--verify", "--json", str(log)],
            "export": ["export", str(log), "-o", str(where / "o.tum"), "--topic",
                       data.draw(st.sampled_from(["/slam/pose", "/ground_truth/pose"]), label="topic")],
            "recover": ["recover", str(log), "-o", str(where / "o.mcap")],
            "plot": ["plot", str(run), "-o", str(where / "figures")]}[command]
    run_case(BUDGETS["mcap"], "mcap", argv, where)


def test_the_fuzzer_ran_within_its_budget():
    """Each test above ran cases within its share of the budget (the cases are not all skipped)."""
    ran = {name: b.cases for name, b in BUDGETS.items()}
    if os.environ.get("SLAMCORE_FUZZ_REPORT"):  # benchmarks/faults.py --property counts the cases
        Path(os.environ["SLAMCORE_FUZZ_REPORT"]).write_text(json.dumps(ran))
    assert all(n >= 10 for n in ran.values()), ran
    assert all(b.start is not None for b in BUDGETS.values()), ran


@pytest.mark.parametrize("breaks", ["\n", "\r", "\x85", "\u2028", "\x0b"])
def test_a_line_break_in_a_users_name_stays_in_one_line(tmp_path, breaks):
    """Found by this fuzzer: a backend name with U+2028 in a config gave a two-line error. Every door that quotes
    what the user wrote: a config value, a file name, an argument argparse refuses, an OSError's file name."""
    config = tmp_path / "c.yaml"
    config.write_text(yaml.safe_dump({"backends": {"default": f"x{breaks}y"}}, allow_unicode=True))
    weird = tmp_path / f"no{breaks}such.yaml"
    blocked = tmp_path / "file"
    blocked.write_text("")
    for argv in (["run", str(config), *QUICK], ["run", str(weird), *QUICK], ["run", str(config), f"a{breaks}b"],
                 ["eval", str(weird), str(weird)], ["run", "/dev/null", "-o", str(blocked / f"o{breaks}"), *QUICK]):
        code, stderr = invoke(argv)
        lines = stderr.splitlines()
        assert code in (1, 2) and len(lines) == 1 and lines[0].startswith("slamcore"), (argv, stderr)
