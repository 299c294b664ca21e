"""The plugin boundary: every call into a plugin's code and every value a plugin hands back goes through here
(docs/reliability.md, "Every plugin call is contained").

A backend, source, sensor or sink is a plugin (the built-in ones too). One rule holds for each call into one:

- `contained(who, hook)` runs the call with Python's stdout sent to stderr (stdout is slamcore's own: `--json`),
  and turns anything it raises other than slamcore's own errors, Ctrl-C or a named file's OSError (an exception
  of any type, `sys.exit` and every other `BaseException` included) into a `PluginError`: one line naming the
  plugin (`describe`: its kind and name, class, entry point and distribution) and the hook, exit 1. The run then
  finishes its outputs as after any runtime failure (summary.json holds the error; run.mcap is whole).
  `os._exit` in a contained call raises `ProcessExit` (`_guard_os_exit`) and is reported the same way; only an
  exit from C code ends slamcore at once, like SIGKILL, leaving `OUT.partial` with every complete log chunk,
  which `slamcore recover` rewrites as a whole log.
- What a plugin returns is checked before the filter uses it: a source's step (`step_arrays`: every field of
  `Step`), a sensor's observations (`sensor_arrays`), the fields a backend writes (`check_field`: dtype and shape
  as `slamcore.state.SCHEMA` says; `check_finite`: finite out of the blocks that cannot overflow) and what a
  block returns (`check_outputs`), each refused in one line naming the plugin and the step or block.
- The backend's own calls outside the blocks (`bind`, `refuses`, the moves) are contained the same way; a run
  whose backend fails in `bind` still finishes its outputs (summary.json holds the error).
"""

from __future__ import annotations

import contextlib
import os
import sys
from collections.abc import Iterator
from typing import Any

import numpy as np

from slamcore.backend import Availability, Deferred
from slamcore.errors import RunError, SlamcoreError
from slamcore.signals import stop_signals_held
from slamcore.state import FIELDS, SCHEMA, ParticleSet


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
    if isinstance(exc, (SystemExit, ProcessExit)):
        return f"a plugin must not exit the process; {_leave_out(who)}"
    return f"{_leave_out(who)}; --debug shows the traceback"


def failure(who: str, hook: str, exc: BaseException) -> PluginError:
    """The one line for a plugin's call that raised `exc`."""
    if isinstance(exc, SystemExit):
        what = f"called sys.exit({exc.code!r})"
    elif isinstance(exc, ProcessExit):
        what = f"called os._exit({exc.code!r})"
    else:
        text = " ".join(str(exc).split())  # one line, whatever the message held
        if len(text) > 300:
            text = text[:300] + "..."
        what = f"{type(exc).__name__}: {text}" if text else type(exc).__name__
    return PluginError(f"{who} failed in {hook}: {what}; {_advice(who, exc)}")


def exit_code(who: str, value: Any) -> int:
    """What a plugin's command returned from `run`, at the boundary: an exit code (an int 0..255), else one line
    naming the command (exit 1), not a TypeError from `sys.exit` or a code the shell wraps around."""
    if isinstance(value, int) and not isinstance(value, bool) and 0 <= value <= 255:
        return value
    raise PluginError(f"{who} returned {value!r:.60} ({type(value).__name__}) from run, not an exit code (an int "
                      f"0 to 255: slamcore.errors.EXIT_OK, ...); {_leave_out(who)}")


_SHUTDOWN: list[bool] = []  # non-empty while a run finishes its outputs (`shutting_down`)


@contextlib.contextmanager
def shutting_down() -> Iterator[None]:
    """While a run finishes its outputs (the backends' `close`, the sinks' `on_finish`; `slamcore.run`): the stop
    signals are ignored then (`StopRequests.finishing`), so a KeyboardInterrupt raised inside a plugin's call is
    that plugin's own, and `contained` makes it the plugin's failure like any other exception."""
    _SHUTDOWN.append(True)
    try:
        yield
    finally:
        _SHUTDOWN.pop()


class contained:  # noqa: N801 (used as a function: `with contained(who, hook):`)
    """One call into a plugin (`who` from `describe`, `hook` the call: `FB3`, `on_step`, `steps`, ...): its
    stdout goes to stderr, and what it raises becomes a `PluginError` naming both, except slamcore's own errors
    (already one line), KeyboardInterrupt (Ctrl-C, SIGTERM; but during the shutdown, `shutting_down`, where the
    signals are ignored, a KeyboardInterrupt is the plugin's failure) and an OSError naming its file (the command
    reports it with the file's name). With `own_stdout` (a plugin's command, `slamcore.cli`) stdout is the
    plugin's output and stays, and a BrokenPipeError (its reader gone: `| head`) is the command's, as for a
    built-in one.

    A class, not a generator: a signal that lands between a generator's yield and the `with` taking hold left
    the generator suspended, and the garbage collector's GeneratorExit then read as the plugin's failure
    ("Exception ignored in: <generator object contained>", a traceback on stderr after a SIGHUP)."""

    __slots__ = ("who", "hook", "own_stdout", "_redirect")

    def __init__(self, who: str, hook: str, own_stdout: bool = False) -> None:
        self.who, self.hook, self.own_stdout = who, hook, own_stdout
        self._redirect: contextlib.AbstractContextManager = (
            contextlib.nullcontext() if own_stdout else contextlib.redirect_stdout(sys.stderr))

    def __enter__(self) -> None:
        global _DEPTH
        _guard_os_exit()
        self._redirect.__enter__()
        _DEPTH += 1

    def __exit__(self, kind: type[BaseException] | None, exc: BaseException | None, tb: Any) -> None:
        global _DEPTH
        _DEPTH -= 1
        self._redirect.__exit__(None, None, None)
        if exc is None or isinstance(exc, SlamcoreError):
            return
        if isinstance(exc, KeyboardInterrupt) and not _SHUTDOWN:
            return
        if isinstance(exc, OSError) and (exc.filename or (self.own_stdout and isinstance(exc, BrokenPipeError))):
            return
        # SystemExit, GeneratorExit, os._exit (ProcessExit), a KeyboardInterrupt during the shutdown, any other
        raise failure(self.who, self.hook, exc) from exc


class ProcessExit(BaseException):
    """A plugin called `os._exit(code)` inside one of its calls (`contained`), in slamcore's own process."""

    def __init__(self, code: int) -> None:
        super().__init__(code)
        self.code = code


_DEPTH = 0  # contained calls in progress
_EXIT: dict[str, Any] = {}  # the real os._exit and the pid whose plugin calls are guarded


def _guard_os_exit() -> None:
    """Make `os._exit` raise `ProcessExit` while a contained call runs in this process, so a plugin's exit ends
    its call, not slamcore (its outputs unfinished, exit 0). Anywhere else (a forked child: multiprocessing ends
    its workers with os._exit; outside plugin calls) it is the real one. An exit from C code is not caught."""
    if _EXIT:
        return
    _EXIT.update(real=os._exit, pid=os.getpid())

    def guarded_exit(code: int) -> None:
        if _DEPTH and os.getpid() == _EXIT["pid"]:
            raise ProcessExit(code)
        _EXIT["real"](code)

    os._exit = guarded_exit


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


#: The largest landmark id a source or sensor may give: ids are stored as int64 (`lm_id`, where -1 marks a free
#: slot, `slamcore.state.FREE`) and as int32 on the GPU backends (GLSL has no 64-bit integers), so a known id is
#: 0 .. 2^31 - 1. (Under unknown association FB4 numbers its own landmarks, step * `ID_STRIDE` + k.)
MAX_ID = 2**31 - 1


def _ids(ids: Any, count: int, who: str, k: int, t: Any) -> np.ndarray | None:
    """Landmark ids as int64 (K,), or None: whole numbers in 0 .. `MAX_ID`, else one line. A negative id would
    read as a free slot's (-1) or be dropped unsaid, and one past `MAX_ID` wraps on a device."""
    if ids is None:
        return None
    arr = np.asarray(ids)
    if arr.size == 0 and count == 0:
        return arr.reshape(0).astype(np.int64)
    if arr.shape != (count,):  # the session's check_step says so in the data's own words
        return arr
    whole = arr.dtype.kind in "iu" or (arr.dtype.kind == "f" and np.all(np.isfinite(arr))
                                       and np.all(arr == np.round(arr)))
    if not whole:
        raise _fail(who, k, t, f"landmark ids that are not integers (dtype {arr.dtype})")
    big = np.abs(arr.astype(float)) >= 2.0**62  # would wrap in int64
    out = np.where(big, -1, arr).astype(np.int64)  # refused below, with the value as given
    bad = big | (out < 0) | (out > MAX_ID)
    if np.any(bad):
        raise _fail(who, k, t, f"landmark id {arr[bad][0]:.0f}, outside 0 .. 2^31 - 1 (ids name landmarks; -1 "
                               "marks a free map slot)")
    return out


def step_arrays(who: str, k: int, step: Any, obs_dim: int) -> tuple[float, np.ndarray, np.ndarray,
                                                                    np.ndarray | None, np.ndarray | None]:
    """A source's step at the boundary: (t, controls (n, 3), z (K, obs_dim), ids (K,) int64 or None, desc (K,) or
    None), and every other field of `Step` checked too: `truth` a finite (3,) pose or None, `raw` a dict. A time
    that is not a finite number, arrays of another shape (a z of (4, 3) with 6 ids is not read as 6 pairs), ids
    that are not whole numbers in 0 .. `MAX_ID`, a truth of another shape are one line naming the source and the
    step. Finiteness, time order (no step back, none of zero duration with odometry) and as many ids as
    observations are the session's `check_step`."""
    for attr in ("t", "controls", "z"):
        if not hasattr(step, attr):
            raise _fail(who, k, None, f"a {type(step).__name__} without '{attr}' (steps() yields Step)")
    t = _time(who, k, step.t)
    controls = _rows(_float_array(step.controls, who, k, t, "controls"), 3, who, k, t, "controls")
    z = _rows(_float_array(step.z, who, k, t, "observations z"), obs_dim, who, k, t, "observations z")
    desc = getattr(step, "desc", None)
    if desc is not None:
        desc = _float_array(desc, who, k, t, "descriptors")
        if desc.shape != (len(z),):
            raise _fail(who, k, t, f"descriptors of shape {desc.shape}, not ({len(z)},)")
    truth = getattr(step, "truth", None)
    if truth is not None:
        truth = _float_array(truth, who, k, t, "a ground-truth pose")
        if truth.shape != (3,) or not np.all(np.isfinite(truth)):
            raise _fail(who, k, t, f"a ground-truth pose of shape {truth.shape} (or not finite), not a finite "
                                   "(x, y, theta) of shape (3,) or None")
    raw = getattr(step, "raw", {})
    if not isinstance(raw, dict) or not all(isinstance(key, str) for key in raw):
        raise _fail(who, k, t, f"raw data that is a {type(raw).__name__}, not a dict of modality names to data")
    return t, controls, z, _ids(getattr(step, "ids", None), len(z), who, k, t), desc


#: The largest magnitude of a step's time `t`, in seconds (the year 2255 as a Unix time; CARMEN's and the
#: datasets' Unix times of 1.1e9 to 1.8e9 s fit): the log stores each time as int64 nanoseconds
#: (`slamcore.record.writer.ns`), which holds |t| < 9.22e9 s, so a time of 1e300 is the source's fault, refused
#: where it comes in, not the mcap sink's overflow later.
MAX_TIME_S = 9e9


def _time(who: str, k: int, t: Any) -> float:
    """A step's `t`: a real number (int, float or a numpy number; not a string, not a bool), finite and within
    +-`MAX_TIME_S`, else one line naming the source and the step."""
    if isinstance(t, bool | np.bool_) or not isinstance(t, int | float | np.integer | np.floating):
        raise _fail(who, k, None, f"a time that is not a number ({t!r:.60})")  # a float in seconds
    value = float(t)
    if not np.isfinite(value):
        raise _fail(who, k, None, f"a time that is not finite ({t!r})")
    if abs(value) > MAX_TIME_S:
        raise _fail(who, k, None, f"a time of {value:.6g} s, beyond +-{MAX_TIME_S:g} s (a log stores times as "
                                  "int64 nanoseconds); give times in seconds from a recent origin")
    return value


def _hook_fail(who: str, hook: str, what: str) -> PluginError:
    return PluginError(f"{who} returned {what} from {hook}(); {_leave_out(who)}")


def _finite(value: Any, who: str, hook: str, shape: str) -> np.ndarray:
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError) as exc:
        raise _hook_fail(who, hook, f"{type(value).__name__} that is not an array of numbers ({exc}), not "
                                    f"{shape}") from None
    return arr


def _source_value(source: Any, who: str, hook: str, value: Any) -> Any:
    """`value`, returned by `source.<hook>()`, checked against the `Source` contract (see `source_call`)."""
    from slamcore.config import RunConfig

    if hook == "resolve_config":
        if not isinstance(value, RunConfig):
            raise _hook_fail(who, hook, f"a {type(value).__name__}, not the run's RunConfig (return the config "
                                        "given, or a model_copy of it)")
        return value
    if hook == "length":
        if value is None:
            return None
        if isinstance(value, bool | np.bool_) or not isinstance(value, int | np.integer) or value < 0:
            raise _hook_fail(who, hook, f"{value!r:.60} ({type(value).__name__}), not a whole number >= 0 or None")
        return int(value)
    if value is None and hook != "initial_pose":
        return None
    if hook == "initial_pose":
        pose = _finite(value, who, hook, "a finite (x, y, theta) of shape (3,)")
        if pose.shape != (3,) or not np.all(np.isfinite(pose)):
            raise _hook_fail(who, hook, f"a pose of shape {pose.shape}{'' if pose.shape != (3,) else ' not finite'}"
                                        ", not a finite (x, y, theta) of shape (3,)")
        return pose
    if hook == "landmarks":
        # (L, 2) points on the ground, or (L, 3) in space (the camera's worlds)
        lm = _finite(value, who, hook, "(L, 2) or (L, 3) finite positions or None")
        if lm.size == 0:
            return lm.reshape(0, 2)
        if lm.ndim != 2 or lm.shape[1] not in (2, 3) or not np.all(np.isfinite(lm)):
            nan = " with NaN or infinite positions" if lm.ndim == 2 and lm.shape[1] in (2, 3) else ""
            raise _hook_fail(who, hook, f"true landmarks of shape {lm.shape}{nan}, not (L, 2) or (L, 3) finite "
                                        "positions or None")
        return lm
    if hook == "landmark_ids":
        arr = np.asarray(value)
        lm = source_call(source, "landmarks")
        want = (0,) if lm is None else (len(lm),)
        if arr.size == 0 and want == (0,):
            return arr.reshape(0).astype(np.int64)
        whole = arr.dtype.kind in "iu" or (arr.dtype.kind == "f" and np.all(np.isfinite(arr))
                                           and np.all(arr == np.round(arr)))
        if arr.shape != want or not whole or np.any(np.abs(arr.astype(float)) > MAX_ID) or np.any(arr < 0):
            raise _hook_fail(who, hook, f"landmark ids of shape {arr.shape} and dtype {arr.dtype}, not one whole "
                                        f"number in 0 .. 2^31 - 1 for each of the {want[0]} true landmarks, or None")
        return arr.astype(np.int64)
    if hook == "reference":
        if not isinstance(value, tuple | list) or len(value) != 2:
            raise _hook_fail(who, hook, f"a {type(value).__name__}, not a pair (t (N,), xy (N, 2)) or None")
        t = _finite(value[0], who, hook, "a pair (t (N,), xy (N, 2))")
        xy = _finite(value[1], who, hook, "a pair (t (N,), xy (N, 2))")
        if t.ndim != 1 or xy.shape != (len(t), 2) or not (np.all(np.isfinite(t)) and np.all(np.isfinite(xy))):
            raise _hook_fail(who, hook, f"a reference of t {t.shape} and xy {xy.shape} (or not finite), not a "
                                        "finite pair (t (N,), xy (N, 2))")
        return t, xy
    raise ValueError(f"no contract for a source's {hook}()")


#: The source hooks `source_call` checks, each against its contract in `slamcore.sources.Source`.
SOURCE_HOOKS = ("resolve_config", "initial_pose", "landmarks", "landmark_ids", "reference", "length")


def source_call(source: Any, hook: str, *args: Any) -> Any:
    """`source.<hook>(*args)`, contained (`contained`) and its return checked, for every hook of `SOURCE_HOOKS`;
    the one door every caller goes through (the session, the evaluator, the log's metadata, `slamcore import`).
    The contract (`slamcore.sources.Source`): `resolve_config` returns a RunConfig; `initial_pose` a finite (3,)
    pose; `landmarks` (L, 2) finite positions or None; `landmark_ids` (L,) whole numbers in 0 .. `MAX_ID`, one per
    landmark, or None; `reference` a finite pair (t (N,), xy (N, 2)) or None; `length` an int >= 0 or None.
    Anything else is one line naming the source and the hook (PluginError, exit 1)."""
    who = describe(source, "source")
    with contained(who, hook):
        value = getattr(source, hook)(*args)
    return _source_value(source, who, hook, value)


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
    if name == "ancestor" and np.size(array):  # particle indices: the one each was copied from, 0 .. M - 1
        bad = (np.asarray(array) < 0) | (np.asarray(array) >= want_shape[0])
        if np.any(bad):
            raise PluginError(f"{who} wrote field 'ancestor' in {block} with {int(np.count_nonzero(bad))} indices "
                              f"outside 0 .. {want_shape[0] - 1} (such as {int(np.asarray(array)[bad][0])}): each is "
                              f"the particle it was copied from; {_leave_out(who)}")


#: What each block may return (`Backend.compute`), and of what kind: a dict of these keys (or None, or a subset:
#: a backend may leave one out), the values `Deferred` until resolved. The reference returns them (FB3 the
#: landmarks removed, FB4 those its full map dropped, FB5 N_eff and whether it resampled); the sinks and the
#: summary read them.
BLOCK_OUTPUTS: dict[str, dict[str, str]] = {"FB1": {}, "association": {}, "FB2": {}, "FB3": {"removed": "count"},
                                            "FB4": {"map_drops": "count"}, "FB5": {"neff": "number",
                                                                                  "resampled": "bool"}}
_KINDS = {"count": "a whole number >= 0", "number": "a real number", "bool": "True or False"}


def _of_kind(value: Any, kind: str) -> bool:
    if kind == "bool":
        return isinstance(value, bool | np.bool_)
    if isinstance(value, bool | np.bool_) or not isinstance(value, int | float | np.integer | np.floating):
        return False
    if kind == "count":
        return isinstance(value, int | np.integer) and value >= 0
    return True


#: How far FB5's N_eff may lie beyond [0, M] and still be a rounding of a value within it (relative to M): a
#: device's float32 sum of M squared weights may err by about M x 1.2e-7 relative in the worst case.
NEFF_TOLERANCE = 1e-3


def check_outputs(who: str, block: str, out: Any, resolved: bool = True, when: str = "",
                  particles: int | None = None) -> dict[str, Any]:
    """A block's outputs at the boundary (`BLOCK_OUTPUTS`): a dict (None is no outputs) of the keys that block may
    return, each of its kind (`neff` a real number, `resampled` a bool, `removed` and `map_drops` whole numbers
    >= 0), else one line naming the backend and the block, not
    a sink's failure later. Unresolved (`resolved=False`), a `Deferred` value waits for its own check. `when`
    names the step (`at step 3 (t=0.400)`). With `particles` (M), a finite N_eff must lie in [0, M] within
    `NEFF_TOLERANCE` x M (1 / sum w^2 of normalised weights cannot leave it; a NaN is `Scheduler._check_neff`'s)."""
    if out is None:
        return {}
    allowed = BLOCK_OUTPUTS.get(block, {})
    if not isinstance(out, dict):
        raise PluginError(f"{who} returned a {type(out).__name__} from {block}{when}, not a dict of its outputs "
                          f"({', '.join(allowed) or 'none: return {}'}); {_leave_out(who)}")
    for key, value in out.items():
        if key not in allowed:
            raise PluginError(f"{who} returned output {key!r} from {block}{when}, which returns "
                              f"{', '.join(allowed) or 'none'}; {_leave_out(who)}")
        if not (isinstance(value, Deferred) and not resolved) and not _of_kind(value, allowed[key]):
            raise PluginError(f"{who} returned {key}={value!r:.60} ({type(value).__name__}) from {block}{when}, not "
                              f"{_KINDS[allowed[key]]}; {_leave_out(who)}")
    neff = out.get("neff")
    if (particles and not isinstance(neff, bool) and isinstance(neff, int | float | np.number)  # a Deferred: later
            and np.isfinite(neff) and not -NEFF_TOLERANCE * particles <= neff <= particles * (1 + NEFF_TOLERANCE)):
        raise PluginError(f"{who} returned neff={neff!r:.30} from {block}{when}, outside [0, {particles}] (N_eff of "
                          f"{particles} particles' normalised weights lies between 0 and {particles}); "
                          f"{_leave_out(who)}")
    if "neff" in out and "resampled" not in out:
        raise PluginError(f"{who} returned neff without resampled from {block}{when}; {_leave_out(who)}")
    return out


def check_step_outputs(who: str, out: Any, blocks: tuple[str, ...], when: str = "",
                       particles: int | None = None, call: str = "compute_step") -> dict[str, dict[str, Any]]:
    """A backend's `compute_step` answer (or one step's of `compute_steps`: `call`) at the boundary: a dict holding
    each of `blocks` once, each block's outputs as `check_outputs` checks them (unresolved; its lines say
    `in compute_step`), else one line naming the backend and what is wrong."""
    names = ", ".join(blocks)
    if not isinstance(out, dict):
        raise PluginError(f"{who} returned a {type(out).__name__} from {call}{when}, not a dict of each "
                          f"block's outputs by block name ({names}); {_leave_out(who)}")
    missing, unknown = [b for b in blocks if b not in out], [str(k) for k in out if k not in blocks]
    if missing or unknown:
        what = "; ".join(([f"no {', '.join(missing)}"] if missing else [])
                         + ([f"unknown blocks {', '.join(unknown)}"] if unknown else []))
        raise PluginError(f"{who} returned {call}'s outputs{when} with {what} (each of {names} once, {{}} for "
                          f"a block without outputs); {_leave_out(who)}")
    return {b: check_outputs(who, b, out[b], resolved=False, when=f" in {call}{when}", particles=particles)
            for b in blocks}


def non_finite_output(who: str, block: str, key: str, value: Any, when: str, given: str) -> PluginError:
    """The line for a block's output that is not finite though what it was `given` was (FB5's N_eff from finite
    log-weights): the backend's fault, named with the block."""
    return PluginError(f"{who} returned {key}={value} from {block}{when} from {given}; {_leave_out(who)}")


#: Blocks whose float fields are finite whenever their inputs are: FB5 normalises finite log-weights and copies
#: particles (association writes integers only). A non-finite field from one of them, given finite fields, is
#: the backend's fault (`check_finite`). FB1-FB4 can overflow on finite input in a conforming backend (a range of
#: 1e308): theirs is the health check's (`slamcore.run.check_health`).
CLOSED_BLOCKS = frozenset({"FB5"})
#: The fields `check_finite` and `finite_floats` look at: the per-particle float fields (pose, pose_pred,
#: pose_cov, log_weight), a few numbers a particle, so a pass costs nothing beside a step. The map's (M x L) FB5
#: only copies, and the health check reads the best particle's.
FINITE_CHECKED = frozenset(f.name for f in SCHEMA if f.dtype == "f" and "L" not in f.shape)


def finite_floats(arrays: dict[str, Any], limit: float = np.inf) -> bool:
    """Whether every field of `FINITE_CHECKED` among `arrays` (field name -> array) is finite, and below `limit`
    in magnitude (a device's float32 turns a finite float64 beyond 3.4e38 into an infinity: no fault of its)."""
    return all(np.all(np.abs(a) < limit) for n, a in arrays.items() if n in FINITE_CHECKED and np.size(a))


def check_finite(who: str, block: str, name: str, array: Any, hook: str = "", when: str = "") -> None:
    """A field (of `FINITE_CHECKED`) a backend wrote in one of the `CLOSED_BLOCKS` from finite inputs (the
    caller knows them finite): not finite is one line naming the backend, the block (and the hook that brought
    it, a download) and the field, not the health check's line blaming the blocks that compute it."""
    if name not in FINITE_CHECKED or np.all(np.isfinite(array)):
        return
    bad = int(np.size(array) - np.count_nonzero(np.isfinite(array)))
    via = f" (as its {hook} sent it)" if hook else ""
    raise PluginError(f"{who} wrote field '{name}' in {block}{when}{via} with {bad} NaN or infinite values from finite "
                      f"inputs, which {block} cannot make; {_leave_out(who)}")


__all__ = ["BLOCK_OUTPUTS", "CLOSED_BLOCKS", "FINITE_CHECKED", "MAX_ID", "MAX_TIME_S", "NEFF_TOLERANCE", "SOURCE_HOOKS",
           "PluginError",
           "check_field", "check_finite", "source_call",
           "check_outputs", "check_step_outputs", "contained", "describe", "exit_code", "failure", "finite_floats",
           "non_finite_output", "sensor_arrays", "shutting_down", "step_arrays", "unexpected"]


def availability(cls: type) -> Availability:
    """`cls.availability()` at the plugin boundary, the one door every caller takes (a run, `plugins`,
    `conformance`): the call is contained (its stdout goes to stderr; anything it raises or exits with, Ctrl-C
    aside, becomes the reason the backend cannot run), and its result must be an `Availability`: anything else
    (True, a string, None) makes the backend unavailable with a reason naming the plugin, so a run that names it
    is one line (exit 2), not an AttributeError later."""
    try:
        with stop_signals_held(), contextlib.redirect_stdout(sys.stderr):  # native imports: no half-done init
            found = cls.availability()
    except KeyboardInterrupt:
        raise
    except BaseException as exc:  # an exit too: a plugin's availability() ends nothing
        return Availability(False, f"its availability() raised {type(exc).__name__}: {exc}")
    if not isinstance(found, Availability):
        return Availability(False, f"its availability() returned {found!r:.60} ({type(found).__name__}), not a "
                                   f"slamcore.Availability(ok, reason); fix {describe(cls, 'backend')}")
    return found
