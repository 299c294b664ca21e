"""Reading back the JSON that slamcore wrote: a run's `summary.json` (`plot`), the summary a log records (`info`)
and `bench --json` records (`bench --from-json`). Issue 27, rule 6: every command meets damaged input with one line.

One rule for each of them: the file is a regular file (`slamcore.inputs.open_input`: a FIFO or a device is
refused, never read), of at most `MAX_JSON_BYTES`, holding JSON of the expected shape; anything else (cut short,
not UTF-8, a list where an object belongs, a record without its fields, a NaN or infinite figure that would be
drawn as an empty or NaN figure) is one line naming the file and what is wrong (ConfigError, exit 2).
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

from slamcore.errors import ConfigError
from slamcore.inputs import open_input

MAX_JSON_BYTES = 64 << 20  # far beyond any summary or bench records slamcore writes


def parse_json(text: str | bytes, where: str, hint: str) -> Any:
    """`text` as JSON; one line (ConfigError) naming `where` and the first problem, with `hint` (what to do)."""
    try:
        return json.loads(text)
    except UnicodeDecodeError:
        raise ConfigError(f"{where}: not UTF-8 text, so not JSON; {hint}") from None
    except RecursionError:
        raise ConfigError(f"{where}: JSON nested too deeply; {hint}") from None
    except ValueError as exc:
        raise ConfigError(f"{where}: not valid JSON ({exc}); {hint}") from None


def load_json(path: str | Path, what: str, hint: str) -> Any:
    """The JSON content of the regular file `path` (`what` names it in the line, `hint` says what to do)."""
    p = Path(path)
    with open_input(p, what) as f:
        try:
            data = f.read(MAX_JSON_BYTES + 1)
        except OSError as exc:
            raise ConfigError(f"{p}: cannot read ({exc.strerror}); check the path of {what}") from None
    if len(data) > MAX_JSON_BYTES:
        raise ConfigError(f"{p}: larger than {MAX_JSON_BYTES >> 20} MiB, so not {what}; {hint}")
    return parse_json(data, str(p), hint)


def summary_dict(value: Any, where: str) -> dict[str, Any]:
    """A run's summary (summary.json, or the one a log records) as a mapping; one line when it is not an object
    whose `steps`, `particles` and `seed` are numbers and whose figures are numbers or null."""
    hint = "it is not the summary.json a run wrote; run the run again (or remove the file)"
    if not isinstance(value, dict):
        raise ConfigError(f"{where}: a summary is a JSON object, this is {type(value).__name__}; {hint}")
    for key in ("steps", "particles", "seed"):
        v = value.get(key)
        if not _number(v):
            raise ConfigError(f"{where}: the summary's {key!r} is {v!r}, not a number; {hint}")
    for key, v in value.items():
        if key.endswith(("_m", "_s", "_deg")) and v is not None and not (_number(v) and math.isfinite(v)):
            raise ConfigError(f"{where}: the summary's {key!r} is {v!r}, not a finite number or null; {hint}")
    check_numbers_finite(value, f"{where}: the summary's", hint)
    return value


def _number(v: Any) -> bool:
    return isinstance(v, int | float) and not isinstance(v, bool)


def _non_finite(value: Any, key: str = "") -> tuple[str, float] | None:
    """The first number in `value` (nested objects and lists included) that is NaN or infinite: its key path and
    value; None when every number is finite."""
    if _number(value):
        return None if math.isfinite(value) else (key, value)
    items = value.items() if isinstance(value, dict) else enumerate(value) if isinstance(value, list) else ()
    for k, v in items:
        found = _non_finite(v, f"{key}.{k}" if key else str(k))
        if found is not None:
            return found
    return None


def check_numbers_finite(value: Any, where: str, hint: str) -> None:
    """Every number that JSON read back holds is finite (Python's json reads `NaN` and `Infinity`, which
    slamcore never writes: summary.json writes null, bench records finite times), or one line (ConfigError)
    naming the first one that is not. The one rule of every reader here, for every numeric field, not only the
    ones a figure draws (a NaN count fails later, where it is turned into a whole number, as a bug)."""
    found = _non_finite(value)
    if found is not None:
        raise ConfigError(f"{where} {found[0]!r} is {found[1]!r}, not a finite number; {hint}")


BENCH_FIELDS = {"backend": str, "block": str, "particles": int, "steps": int, "median_ms": float}


def bench_records(paths: list[str | Path]) -> list[dict[str, Any]]:
    """The records of `slamcore bench --json` files, in order: a list of objects, each with a backend and block
    name, whole positive particle and step counts and a finite, non-negative median_ms. One line naming the file
    and the first record that is not (a NaN median would be drawn as a figure with nothing on it)."""
    hint = "give a file that `slamcore bench --json` wrote"
    out: list[dict[str, Any]] = []
    for path in paths:
        recs = load_json(path, "--from-json (bench records)", hint)
        if not isinstance(recs, list):
            raise ConfigError(f"--from-json {path}: holds a JSON {type(recs).__name__}, not a list of records; {hint}")
        for i, r in enumerate(recs, 1):
            where = f"--from-json {path}: record {i}"
            if not isinstance(r, dict):
                raise ConfigError(f"{where} is {type(r).__name__}, not an object; {hint}")
            check_numbers_finite(r, f"{where}:", hint)
            for key, kind in BENCH_FIELDS.items():
                v = r.get(key)
                if kind is str:
                    ok = isinstance(v, str) and bool(v)
                elif kind is int:
                    ok = _number(v) and float(v) == int(v) and v > 0
                else:
                    ok = _number(v) and math.isfinite(v) and v >= 0
                if not ok:
                    expected = {str: "a name", int: "a positive whole number"}.get(kind, "a finite number, 0 or more")
                    raise ConfigError(f"{where}: {key!r} is {v!r}, expected {expected}; {hint}")
            out.append(r)
    if not out:
        raise ConfigError(f"--from-json {', '.join(map(str, paths))}: no records; {hint}")
    return out


__all__ = ["MAX_JSON_BYTES", "bench_records", "check_numbers_finite", "load_json", "parse_json", "summary_dict"]
