"""Trajectory accuracy: TUM files, timestamp association, SE(2) alignment, ATE and RPE."""

from __future__ import annotations

import warnings
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from slamcore.errors import ConfigError, RunError
from slamcore.inputs import open_text
from slamcore.models.motion import wrap_angle


def sigma_ellipses(cov: np.ndarray, n_sigma: float = 2.0) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Full major and minor axes and yaw [rad] of the n-sigma ellipses of 2x2 covariances (N, 2, 2)."""
    vals, vecs = np.linalg.eigh(cov)
    vals = np.maximum(vals, 0.0)
    return (2 * n_sigma * np.sqrt(vals[:, 1]), 2 * n_sigma * np.sqrt(vals[:, 0]),
            np.arctan2(vecs[:, 1, 1], vecs[:, 0, 1]))


def pose_to_tum_row(t: float, pose: np.ndarray) -> str:
    """`t x y z qx qy qz qw` of a planar pose (z = 0, rotation about z)."""
    half = 0.5 * pose[2]
    zero = "0.000000000"
    return f"{t:.6f} {pose[0]:.9f} {pose[1]:.9f} {zero} {zero} {zero} {np.sin(half):.9f} {np.cos(half):.9f}"


POSITION_ONLY = "# slamcore: position-only ground truth"  # a TUM file's first line when it has no orientation


def write_tum(path: str | Path, t: np.ndarray, poses: np.ndarray, header: list[str] = ()) -> None:
    """A TUM file of planar poses (N, 3), after `header` (comment lines, each starting with '#': evo skips them)."""
    with open(path, "w") as f:
        for line in header:
            f.write(line + "\n")
        for ti, p in zip(t, poses, strict=True):
            f.write(pose_to_tum_row(float(ti), p) + "\n")


def is_position_only(path: str | Path) -> bool:
    """Whether a TUM file says (first line POSITION_ONLY) that its orientations are not measured."""
    with open_text(path, "a TUM file") as f:  # not a FIFO or a device; a line of at most 1 MiB (slamcore.inputs)
        return f.readline().startswith(POSITION_ONLY)


def read_tum(path: str | Path) -> tuple[np.ndarray, np.ndarray]:
    """Times (N,) and planar poses (N, 3) of a TUM file (yaw from the quaternion, normalised first); one line
    (RunError, exit 1) for a line that is not 8 numbers, a NaN or infinite value, a zero quaternion (no
    orientation: its yaw would silently read as 0), a time before the line above and a time the line above has
    already (two poses at one time: which is the trajectory's is a guess, and `eval` would count the time twice).
    The file is read through `slamcore.inputs.open_text` (lines of at most 1 MiB, a share of the memory; exit 2)."""
    p = Path(path)
    try:
        with open_text(p, "a TUM file", errors="strict") as f:  # not a FIFO or a device; bounded (slamcore.inputs)
            lines = list(f)
    except OSError as exc:
        raise ConfigError(f"{p}: cannot read ({exc.strerror}); check the path") from None
    except UnicodeDecodeError as exc:
        raise RunError(f"{p}: not a text file (byte 0x{exc.object[exc.start]:02x} at offset {exc.start}); expected "
                       "TUM lines 't x y z qx qy qz qw'") from None
    rows, lines_of = [], []
    for i, line in enumerate(lines, 1):
        s = line.strip()
        if not s or s.startswith("#"):
            continue
        parts = s.replace(",", " ").split()
        try:
            vals = [float(v) for v in parts]
        except ValueError:
            raise RunError(f"{p}, line {i}: not a number in {s[:60]!r}; expected 't x y z qx qy qz qw'") from None
        if len(vals) != 8:
            raise RunError(f"{p}, line {i}: {len(vals)} values, expected 8 ('t x y z qx qy qz qw')")
        if not np.all(np.isfinite(vals)):
            raise RunError(f"{p}, line {i}: NaN or infinite value")
        if not any(vals[4:]):
            raise RunError(f"{p}, line {i}: a zero quaternion (qx qy qz qw all 0) gives no orientation; write the "
                           "pose's rotation (0 0 0 1 for none)")
        if rows and vals[0] < rows[-1][0]:
            raise RunError(f"{p}, line {i}: time {vals[0]} is before the previous line's {rows[-1][0]}; a "
                           "trajectory is in time order (sort the file by its first column)")
        if rows and vals[0] == rows[-1][0]:
            raise RunError(f"{p}, line {i}: time {vals[0]!r} repeats the time of line {lines_of[-1]}; a trajectory "
                           "has one pose a time (remove one of the two lines)")
        rows.append(vals)
        lines_of.append(i)
    if not rows:
        raise RunError(f"{p}: no poses in the file")
    a = np.array(rows)
    return a[:, 0], np.column_stack([a[:, 1], a[:, 2], quaternion_yaw(a[:, 4:8])])


def quaternion_yaw(q: np.ndarray) -> np.ndarray:
    """The yaw [rad] of quaternions (N, 4) as (qx, qy, qz, qw), each of any length but zero: scaled by its largest
    component, then normalised, so that neither 1e308 nor 1e-200 over- or underflows (the formula holds for unit
    quaternions only)."""
    q = np.asarray(q, float).reshape(-1, 4)
    q = q / np.max(np.abs(q), axis=1, keepdims=True)
    q = q / np.linalg.norm(q, axis=1, keepdims=True)
    qx, qy, qz, qw = q[:, 0], q[:, 1], q[:, 2], q[:, 3]
    return np.arctan2(2 * (qw * qz + qx * qy), 1 - 2 * (qy * qy + qz * qz))


def associate(t_a: np.ndarray, t_b: np.ndarray, max_dt: float = 0.02) -> tuple[np.ndarray, np.ndarray]:
    """Index pairs (i, j) with |t_a[i] - t_b[j]| <= max_dt, each t_a matched to its nearest t_b."""
    j = np.clip(np.searchsorted(t_b, t_a), 1, len(t_b) - 1) if len(t_b) > 1 else np.zeros(len(t_a), int)
    if len(t_b) > 1:
        j = np.where(np.abs(t_b[j - 1] - t_a) <= np.abs(t_b[j] - t_a), j - 1, j)
    ok = np.abs(t_b[j] - t_a) <= max_dt
    return np.nonzero(ok)[0], j[ok]


def align_se2(est: np.ndarray, gt: np.ndarray) -> np.ndarray:
    """The SE(2) transform (x, y, theta) that best maps est positions onto gt positions (least squares)."""
    ce, cg = est[:, :2].mean(0), gt[:, :2].mean(0)
    A, B = est[:, :2] - ce, gt[:, :2] - cg
    H = A.T @ B
    th = np.arctan2(H[0, 1] - H[1, 0], H[0, 0] + H[1, 1])
    R = np.array([[np.cos(th), -np.sin(th)], [np.sin(th), np.cos(th)]])
    t = cg - R @ ce
    return np.array([t[0], t[1], th])


def apply_se2(T: np.ndarray, poses: np.ndarray) -> np.ndarray:
    c, s = np.cos(T[2]), np.sin(T[2])
    out = poses.copy()
    out[:, 0] = T[0] + c * poses[:, 0] - s * poses[:, 1]
    out[:, 1] = T[1] + s * poses[:, 0] + c * poses[:, 1]
    out[:, 2] = wrap_angle(poses[:, 2] + T[2])
    return out


def invert_se2(T: np.ndarray) -> np.ndarray:
    """The inverse of an SE(2) transform (x, y, theta)."""
    c, s = np.cos(T[2]), np.sin(T[2])
    return np.array([-(c * T[0] + s * T[1]), s * T[0] - c * T[1], -T[2]])


def ate_rmse(est: np.ndarray, gt: np.ndarray) -> float:
    """Root-mean-square position error of matched poses."""
    d = est[:, :2] - gt[:, :2]
    return float(np.sqrt(np.mean(np.sum(d * d, axis=1))))


MAP_GATE_M = 2.0  # a mapped landmark further than this from every surveyed one is left unmatched (by position)


def assignment(cost: np.ndarray) -> np.ndarray:
    """The one-to-one assignment of least total cost of a cost matrix (n, m) (the Hungarian method, Kuhn-Munkres,
    in O(n^2 m)): for each row its column, -1 for the rows left over when n > m. Exact, so `match_landmarks` needs
    no scipy."""
    cost = np.asarray(cost, float)
    n, m = cost.shape
    if n > m:
        cols = assignment(cost.T)
        out = np.full(n, -1, dtype=np.int64)
        out[cols[cols >= 0]] = np.nonzero(cols >= 0)[0]
        return out
    u, v = np.zeros(n + 1), np.zeros(m + 1)
    p = np.zeros(m + 1, dtype=np.int64)  # p[j]: the row (1-based) column j holds, 0 for none
    way = np.zeros(m + 1, dtype=np.int64)
    for i in range(1, n + 1):
        p[0], j0 = i, 0
        minv = np.full(m + 1, np.inf)
        used = np.zeros(m + 1, dtype=bool)
        while True:
            used[j0] = True
            i0 = p[j0]
            cur = cost[i0 - 1] - u[i0] - v[1:]
            free = ~used[1:]
            better = free & (cur < minv[1:])
            minv[1:][better] = cur[better]
            way[1:][better] = j0
            cand = np.where(free, minv[1:], np.inf)
            j1 = int(np.argmin(cand)) + 1
            delta = cand[j1 - 1]
            held = np.nonzero(used)[0]
            u[p[held]] += delta
            v[held] -= delta
            minv[1:][free] -= delta
            j0 = j1
            if p[j0] == 0:
                break
        while j0:
            j1 = way[j0]
            p[j0] = p[j1]
            j0 = j1
    out = np.full(n, -1, dtype=np.int64)
    rows = p[1:]
    out[rows[rows > 0] - 1] = np.nonzero(rows > 0)[0]
    return out


def match_landmarks(est: np.ndarray, truth: np.ndarray, gate: float = MAP_GATE_M) -> tuple[np.ndarray, np.ndarray]:
    """Index pairs (i, j) matching mapped landmarks est (N, d) to surveyed ones truth (L, d) by position: one to one
    (no landmark of either is matched twice) and each pair closer than `gate` [m]. Of all matchings of min(N, L)
    pairs, the one of least sum of min(d^2, gate^2) (an exact assignment, `assignment`), its pairs at the gate or
    beyond then dropped; so a duplicate or misplaced landmark takes no other's truth, as a nearest-first pairing
    would let it."""
    est, truth = np.asarray(est, float), np.asarray(truth, float)
    if len(est) == 0 or len(truth) == 0:
        return np.zeros(0, np.int64), np.zeros(0, np.int64)
    d2 = np.sum((est[:, None, :] - truth[None, :, :]) ** 2, axis=2)
    near = np.isfinite(d2) & (d2 < gate * gate)
    rows, cols = np.nonzero(near.any(1))[0], np.nonzero(near.any(0))[0]  # the others can match nothing
    if not len(rows):
        return np.zeros(0, np.int64), np.zeros(0, np.int64)
    sub = np.where(near[np.ix_(rows, cols)], d2[np.ix_(rows, cols)], gate * gate)
    to = assignment(sub)
    keep = to >= 0
    i, j = rows[keep], cols[to[keep]]
    inside = near[i, j]
    return i[inside], j[inside]


def map_errors(est_ids: np.ndarray, est: np.ndarray, true_ids: np.ndarray | None, truth: np.ndarray,
               by_id: bool = True, gate: float = MAP_GATE_M, match_at: np.ndarray | None = None) -> np.ndarray:
    """Distance [m] of each mapped landmark to the surveyed landmark it is matched to, NaN for those matched to
    none. With `by_id` (known association: the map's ids are the survey's) and a survey with ids, a landmark is
    matched to the surveyed one of its id; otherwise by position (`match_landmarks`, within `gate`), on the
    positions `match_at` where given (the map after an SE(2) alignment, so that a frame's offset does not decide
    which landmark is which)."""
    est = np.asarray(est, float)
    out = np.full(len(est), np.nan)
    if len(est) == 0 or len(truth) == 0:
        return out
    # a map and a survey of different dimensions (a 2-D map of points surveyed in space) compare on the ground
    dim = min(est.shape[1], np.shape(truth)[1])
    est, truth = est[:, :dim], np.asarray(truth, float)[:, :dim]
    if match_at is not None:
        match_at = np.asarray(match_at, float)[:, :dim]
    if by_id and true_ids is not None:
        index = {int(i): k for k, i in enumerate(true_ids)}
        to = np.array([index.get(int(i), -1) for i in est_ids], dtype=np.int64)
        i = np.nonzero(to >= 0)[0]
        j = to[i]
    else:
        i, j = match_landmarks(est if match_at is None else match_at, truth, gate)
    out[i] = np.linalg.norm(est[i] - truth[j], axis=1)
    return out


def map_rmse(est_ids: np.ndarray, est: np.ndarray, true_ids: np.ndarray | None, truth: np.ndarray,
             by_id: bool = True, gate: float = MAP_GATE_M, match_at: np.ndarray | None = None) -> tuple[float, int]:
    """RMSE [m] of mapped landmarks against surveyed ones, and how many were compared (NaN, 0 for none): matched
    as `map_errors` matches them."""
    err = map_errors(est_ids, est, true_ids, truth, by_id, gate, match_at)
    d = err[np.isfinite(err)]
    if not len(d):
        return float("nan"), 0
    return float(np.sqrt(np.mean(d * d))), len(d)


def body_point(poses: np.ndarray, point: tuple[float, float]) -> np.ndarray:
    """Poses (N, 3) moved to a vehicle-fixed point (x forward, y left of the pose's origin), heading kept."""
    c, s = np.cos(poses[:, 2]), np.sin(poses[:, 2])
    px, py = point
    return np.column_stack([poses[:, 0] + px * c - py * s, poses[:, 1] + px * s + py * c, poses[:, 2]])


def max_jump(est: np.ndarray, dead_reckoning: np.ndarray) -> float:
    """The largest amount [m] by which the estimate moved further than dead reckoning in one step: how far the
    filter teleported (a divergence check that needs no ground truth)."""
    if len(est) < 2:
        return 0.0
    moved = np.hypot(*np.diff(est[:, :2], axis=0).T)
    rolled = np.hypot(*np.diff(dead_reckoning[:, :2], axis=0).T)
    return float(np.max(moved - rolled, initial=0.0))


def scan_points(pose: np.ndarray, ranges: np.ndarray, angle_min: float, angle_max: float,
                mount: tuple[float, float, float] = (0.0, 0.0, 0.0), max_range: float = np.inf) -> np.ndarray:
    """The world points (N, 2) of a scan's returns seen from a vehicle pose, the sensor at `mount` on it."""
    r = np.asarray(ranges, float)
    a = np.linspace(angle_min, angle_max, r.size)
    ok = np.isfinite(r) & (r <= max_range)
    c, s = np.cos(pose[2]), np.sin(pose[2])
    sx, sy = pose[0] + mount[0] * c - mount[1] * s, pose[1] + mount[0] * s + mount[1] * c
    phi = pose[2] + mount[2] + a[ok]
    return np.column_stack([sx + r[ok] * np.cos(phi), sy + r[ok] * np.sin(phi)])


def read_relations(path: str | Path) -> np.ndarray:
    """Relations (N, 5) of a Kuemmerle et al. `.relations` file (`t1 t2 dx dy dz droll dpitch dyaw` a line):
    t1, t2 and the planar part dx, dy, dyaw of the true pose of t2 in the frame of t1."""
    try:
        # not a FIFO or a device, bounded; an empty file is numpy's UserWarning, said below in one line
        with open_text(path, "a relations file", errors="strict") as f, warnings.catch_warnings():
            warnings.simplefilter("ignore", UserWarning)
            a = np.loadtxt(f, ndmin=2, comments="#")
    except (OSError, ValueError, UnicodeDecodeError) as exc:
        raise RunError(f"{path}: not a relations file ({exc}); expected lines of t1 t2 dx dy dz droll dpitch dyaw") \
            from None
    if not a.size:
        raise RunError(f"{path}: holds no relations; expected lines of t1 t2 dx dy dz droll dpitch dyaw")
    if a.shape[1] != 8:
        raise RunError(f"{path}: {a.shape[1]} columns, expected 8 (t1 t2 dx dy dz droll dpitch dyaw)")
    bad = np.nonzero(~np.all(np.isfinite(a), axis=1))[0]
    if bad.size:  # a NaN relation would make every figure NaN, with exit 0
        raise RunError(f"{path}: relation {bad[0] + 1} holds a NaN or infinite value; fix or remove it")
    return a[:, [0, 1, 2, 3, 7]]


def pose_at(t_est: np.ndarray, est: np.ndarray, t: np.ndarray) -> np.ndarray:
    """Poses (N, 3) of a trajectory linearly interpolated at times t (the heading through its unwrapped angle)."""
    th = np.unwrap(est[:, 2])
    return np.column_stack([np.interp(t, t_est, est[:, 0]), np.interp(t, t_est, est[:, 1]),
                            wrap_angle(np.interp(t, t_est, th))])


def relations_errors(t_est: np.ndarray, est: np.ndarray, relations: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The metric of Kuemmerle et al. (2009) per relation inside the trajectory's time span: the estimate's relative
    pose delta = x1^-1 x2 against the true one delta*, as the translation [m] and rotation [rad] of
    delta*^-1 delta (so a relation's error does not depend on where it lies on the path)."""
    inside = (relations[:, 0] >= t_est[0]) & (relations[:, 1] <= t_est[-1])
    r = relations[inside]
    a, b = pose_at(t_est, est, r[:, 0]), pose_at(t_est, est, r[:, 1])
    c, s = np.cos(a[:, 2]), np.sin(a[:, 2])
    dx, dy = b[:, 0] - a[:, 0], b[:, 1] - a[:, 1]
    ex, ey, eth = c * dx + s * dy, -s * dx + c * dy, wrap_angle(b[:, 2] - a[:, 2])  # delta
    cr, sr = np.cos(r[:, 4]), np.sin(r[:, 4])
    tx, ty = ex - r[:, 2], ey - r[:, 3]
    return np.hypot(cr * tx + sr * ty, -sr * tx + cr * ty), np.abs(wrap_angle(eth - r[:, 4]))


def _relative(poses: np.ndarray, delta: int) -> np.ndarray:
    a, b = poses[:-delta], poses[delta:]
    c, s = np.cos(a[:, 2]), np.sin(a[:, 2])
    dx, dy = b[:, 0] - a[:, 0], b[:, 1] - a[:, 1]
    return np.column_stack([c * dx + s * dy, -s * dx + c * dy, wrap_angle(b[:, 2] - a[:, 2])])


def rpe(est: np.ndarray, gt: np.ndarray, delta: int = 1) -> tuple[float, float]:
    """Relative pose error over `delta` poses: translational RMSE [m] and rotational RMSE [rad]."""
    if len(est) <= delta:
        return float("nan"), float("nan")
    e, g = _relative(est, delta), _relative(gt, delta)
    dt = e[:, :2] - g[:, :2]
    dr = wrap_angle(e[:, 2] - g[:, 2])
    return float(np.sqrt(np.mean(np.sum(dt * dt, 1)))), float(np.sqrt(np.mean(dr * dr)))


@dataclass
class Evaluation:
    pairs: int
    ate_rmse_m: float
    rpe_trans_m: float
    rpe_rot_deg: float
    alignment: np.ndarray | None


def evaluate(t_est, est, t_gt, gt, align: bool = False, max_dt: float = 0.02, delta: int = 1,
             point: tuple[float, float] | None = None, interpolate: bool = False,
             position_only: bool = False) -> Evaluation:
    """ATE (after SE(2) alignment when `align`) and RPE over `delta` poses of all pairs i, i + delta (evo_rpe's
    `--all_pairs --delta_unit f`). The estimate is first moved to the vehicle-fixed `point` (what the ground
    truth measures, such as a GPS antenna) and, with `interpolate`, linearly interpolated at the truth's times
    inside its span (as summary.json scores a reference of its own times); otherwise each estimated pose is paired
    with the truth nearest in time within `max_dt`. RPE is NaN for `position_only` truth (no orientation)."""
    if point is not None:
        est = body_point(est, point)
    if interpolate:
        inside = (t_gt >= t_est[0]) & (t_gt <= t_est[-1])
        est, t_est = pose_at(t_est, est, t_gt[inside]), t_gt[inside]
    i, j = associate(t_est, t_gt, max_dt)
    if len(i) < 2:
        raise RunError(f"only {len(i)} poses matched in time (max_dt={max_dt} s); are the two files of one run?")
    if not position_only and len(i) <= delta:
        raise RunError(f"RPE over {delta} poses needs more than {delta} matched poses, {len(i)} matched; give a "
                       "smaller --delta")
    e, g = est[i], gt[j]
    T = None
    with np.errstate(all="ignore"):  # finite input can still overflow (1e308): checked below, one line
        if align:
            T = align_se2(e, g)
            e = apply_se2(T, e)
        tr, rot = (float("nan"), float("nan")) if position_only else rpe(e, g, delta)
        ev = Evaluation(len(i), ate_rmse(e, g), tr, float(np.degrees(rot)), T)
    figures = [ev.ate_rmse_m] + ([] if position_only else [ev.rpe_trans_m, ev.rpe_rot_deg]) + \
        ([] if T is None else list(T))
    if not np.all(np.isfinite(figures)):  # never a NaN or infinite figure with exit 0
        largest = float(np.max(np.abs(np.concatenate([est[i][:, :2].ravel(), g[:, :2].ravel()]))))
        raise RunError(f"the figures are not finite: the poses reach {largest:.3g} m, beyond what the arithmetic "
                       "of the errors holds; are these trajectories in metres?")
    return ev
