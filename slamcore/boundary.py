"""The plugin boundary: every call into a plugin's code and every value a plugin hands back goes through here
(docs/reliability.md, "Every plugin call is contained").

A backend, source, sensor or sink is a plugin (the built-in ones too). One rule holds for each call into one:

- `contained(who, hook)` runs the call with Python's stdout sent to stderr (stdout is slamcore's own: `--json`),
  and turns anything it raises other than slamcore's own errors, Ctrl-C or a named file's OSError (an exception
  of any type, `sys.exit` and every other `BaseException` included) into a `PluginError`: one line naming the
  plugin (`describe`: its kind and name, class, entry point and distribution) and the hook, exit 1. The run then
  finishes its outputs as after any runtime failure (summary.json holds the error; run.mcap is whole).
  `os._exit` cannot be caught in a process: it ends slamcore at once, like SIGKILL; the run's folder stays
  `OUT.partial` with every complete log chunk, which `slamcore recover` rewrites as a whole log.
- What a plugin returns is checked before the filter uses it: a source's step (`step_arrays`), a sensor's
  observations (`sensor_arrays`) and the fields a backend writes (`check_field`: dtype and shape as
  `slamcore.state.SCHEMA` says), each refused in one line naming the plugin and the step.
"""

from __future__ import annotations

import contextlib
import sys
from collections.abc import Iterator
from typing import Any

import numpy as np

from slamcore.errors import RunError, SlamcoreError
from slamcore.state import FIELDS, ParticleSet


class PluginError(RunError):
    """A plugin's call raised, exited or returned what the filter cannot use (exit 1)."""


def describe(obj: Any, what: str = "", name: str = "") -> str:
    """`backend 'x' (class pkg.mod.Cls, plugin 'ep' of dist)`: a plugin object or class, by the registry's
    record of where it came from (`slamcore.plugins.origin`)."""
    from slamcore.plugins import origin

    cls = obj if isinstance(obj, type) else type(obj)
    name = name or getattr(cls, "name", "") or getattr(cls, "kind", "") or cls.__name__
    info = origin(cls)
    where = f"class {cls.__module__}.{cls.__qualname__}"
    if info is not None:
        where += (", built-in plugin" if info.builtin else ", plugin") + f" '{info.name}'"
        if not info.builtin and info.distribution:
            where += f" of {info.distribution}"
    label = f"{what + ' ' if what else ''}'{name}' ({where})"
    if info is not None:
        _LEAVE_OUT[label] = f"{info.distribution}:{info.name}" if info.distribution else info.name
    return label


_LEAVE_OUT: dict[str, str] = {}  # describe's label -> the SLAMCORE_PLUGINS name that leaves the plugin out


def _leave_out(who: str) -> str:
    return f"fix the plugin or leave it out (SLAMCORE_PLUGINS=-{_LEAVE_OUT.get(who, 'NAME')})"


def _advice(who: str, exc: BaseException) -> str:
    if isinstance(exc, SystemExit):
        return f"a plugin must not exit the process; {_leave_out(who)}"
    return f"{_leave_out(who)}; --debug shows the traceback"


def failure(who: str, hook: str, exc: BaseException) -> PluginError:
    """The one line for a plugin's call that raised `exc`."""
    if isinstance(exc, SystemExit):
        what = f"called sys.exit({exc.code!r})"
    else:
        text = " ".join(str(exc).split())  # one line, whatever the message held
        if len(text) > 300:
            text = text[:300] + "..."
        what = f"{type(exc).__name__}: {text}" if text else type(exc).__name__
    return PluginError(f"{who} failed in {hook}: {what}; {_advice(who, exc)}")


@contextlib.contextmanager
def contained(who: str, hook: str) -> Iterator[None]:
    """One call into a plugin (`who` from `describe`, `hook` the call: `FB3`, `on_step`, `steps`, ...): its
    stdout goes to stderr, and what it raises becomes a `PluginError` naming both, except slamcore's own errors
    (already one line), KeyboardInterrupt (Ctrl-C, SIGTERM) and an OSError naming its file (the command reports
    it with the file's name)."""
    with contextlib.redirect_stdout(sys.stderr):
        try:
            yield
        except (SlamcoreError, KeyboardInterrupt):
            raise
        except OSError as exc:
            if exc.filename:
                raise
            raise failure(who, hook, exc) from exc
        except BaseException as exc:  # SystemExit, GeneratorExit and any other exit too
            raise failure(who, hook, exc) from exc


def unexpected(exc: BaseException) -> str:
    """The one line for an exception that is neither slamcore's own nor a contained plugin call's (a bug of
    slamcore's, or a plugin's call outside the contained ones): the same treatment as a plugin's, exit 1."""
    if isinstance(exc, SystemExit):
        return (f"something called sys.exit({exc.code!r}) during the command; a plugin must not exit the process: "
                "--debug shows where")
    text = " ".join(str(exc).split())
    return (f"unexpected {type(exc).__name__}{': ' + text[:300] if text else ''}; this is a bug: --debug shows "
            "the traceback, please report it")


def _fail(who: str, k: int, t: Any, what: str) -> PluginError:
    when = f"step {k}" + (f" (t={t:.3f})" if isinstance(t, float) and np.isfinite(t) else "")
    return PluginError(f"{who} returned {what} at {when}; {_leave_out(who)}")


def _float_array(value: Any, who: str, k: int, t: Any, name: str) -> np.ndarray:
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError) as exc:
        raise _fail(who, k, t, f"{name} that is not an array of numbers ({type(exc).__name__}: {exc})") from None
    return arr


def _rows(arr: np.ndarray, width: int, who: str, k: int, t: Any, name: str) -> np.ndarray:
    """(n, width) as given, or an empty array of any shape as (0, width); nothing else is reshaped."""
    if arr.size == 0:
        return arr.reshape(0, width)
    if arr.ndim != 2 or arr.shape[1] != width:
        raise _fail(who, k, t, f"{name} of shape {arr.shape}, not (n, {width})")
    return arr


def _ids(ids: Any, count: int, who: str, k: int, t: Any) -> np.ndarray | None:
    if ids is None:
        return None
    arr = np.asarray(ids)
    if arr.size == 0 and count == 0:
        return arr.reshape(0).astype(np.int64)
    if arr.shape != (count,):  # the session's check_step says so in the data's own words
        return arr
    if arr.dtype.kind in "iu":
        return arr.astype(np.int64)
    if arr.dtype.kind == "f" and np.all(np.isfinite(arr)) and np.all(arr == np.round(arr)) \
            and np.all(np.abs(arr) < 2.0**62):
        return arr.astype(np.int64)
    raise _fail(who, k, t, f"landmark ids that are not integers (dtype {arr.dtype})")


def step_arrays(who: str, k: int, step: Any, obs_dim: int) -> tuple[float, np.ndarray, np.ndarray,
                                                                    np.ndarray | None, np.ndarray | None]:
    """A source's step at the boundary: (t, controls (n, 3), z (K, obs_dim), ids (K,) int64 or None, desc (K,) or
    None). A time that is not a finite number, arrays of another shape (a z of (4, 3) with 6 ids is not read as
    6 pairs) or ids that are not integers are one line naming the source and the step. Finiteness, time order and
    as many ids as observations are the session's `check_step`."""
    for attr in ("t", "controls", "z"):
        if not hasattr(step, attr):
            raise _fail(who, k, None, f"a {type(step).__name__} without '{attr}' (steps() yields Step)")
    t = step.t
    try:
        t = float(t)
    except (TypeError, ValueError):
        raise _fail(who, k, None, f"a time that is not a number ({t!r})") from None
    if not np.isfinite(t):
        raise _fail(who, k, None, f"a time that is not finite ({t!r})")
    controls = _rows(_float_array(step.controls, who, k, t, "controls"), 3, who, k, t, "controls")
    z = _rows(_float_array(step.z, who, k, t, "observations z"), obs_dim, who, k, t, "observations z")
    desc = getattr(step, "desc", None)
    if desc is not None:
        desc = _float_array(desc, who, k, t, "descriptors")
        if desc.shape != (len(z),):
            raise _fail(who, k, t, f"descriptors of shape {desc.shape}, not ({len(z)},)")
    return t, controls, z, _ids(getattr(step, "ids", None), len(z), who, k, t), desc


def sensor_arrays(who: str, k: int, t: float, seen: Any, obs_dim: int) -> tuple[np.ndarray, np.ndarray | None,
                                                                               np.ndarray | None]:
    """A sensor's observations at the boundary: (z (K, obs_dim) finite, ids (K,) int64 or None, descriptors (K,)
    finite or None), or one line naming the sensor and the step."""
    for attr in ("z", "ids"):
        if not hasattr(seen, attr):
            raise _fail(who, k, t, f"{type(seen).__name__} without '{attr}' (observe returns Observations)")
    z = _rows(_float_array(seen.z, who, k, t, "observations z"), obs_dim, who, k, t, "observations z")
    if not np.all(np.isfinite(z)):
        raise _fail(who, k, t, "NaN or infinite observations")
    ids = _ids(seen.ids, len(z), who, k, t)
    if ids is not None and ids.shape != (len(z),):
        raise _fail(who, k, t, f"{len(z)} observations but ids of shape {ids.shape}, not ({len(z)},)")
    desc = getattr(seen, "descriptors", None)
    if desc is not None:
        desc = _float_array(desc, who, k, t, "descriptors")
        if desc.shape != (len(z),) or not np.all(np.isfinite(desc)):
            raise _fail(who, k, t, f"descriptors of shape {desc.shape} (or not finite), not ({len(z)},)")
    return z, ids, desc


def check_field(who: str, block: str, name: str, array: Any, state: ParticleSet) -> None:
    """A field a backend wrote (or sent back) has the schema's shape and kind of dtype (`SCHEMA`: a float field
    floating point, float64 on the host and float32 on a device; the counters and ids integers), else one line
    naming the backend, the block and the field: a pose stored as int64 would otherwise be rounded into a map of
    nothing."""
    f = FIELDS[name]
    want_dtype = f.numpy_dtype(state.float_dtype)
    want_shape = f.resolve(state.dims)
    dtype, shape = getattr(array, "dtype", None), getattr(array, "shape", None)
    kind = "f" if f.dtype == "f" else "iu"  # a device's float32 copy is a float field's, an int64 pose is not
    if not isinstance(dtype, np.dtype) or dtype.kind not in kind or tuple(shape or ()) != want_shape:
        raise PluginError(f"{who} wrote field '{name}' in {block} as {dtype} of shape {shape}, but the schema "
                          f"(slamcore.state.SCHEMA) says {want_dtype} of shape {want_shape}; {_leave_out(who)}")


__all__ = ["PluginError", "check_field", "contained", "describe", "failure", "sensor_arrays", "step_arrays",
           "unexpected"]
