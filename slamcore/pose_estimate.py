"""The filter's answer a step: the weighted mean of the particles' dominant cluster, with its covariance
(docs/architecture.md, "The estimate, the mean pose and the best path").

The weighted mean of all particles lies between hypotheses when the particles split (a 50/50 split 12 m apart puts
it 6 m from both); the dominant cluster's mean follows the heavier one, and is the weighted mean of all particles
while they form one connected cloud.

`BoundedFollow` makes either estimate continuous (`filter.estimate_follow`): it is carried by each step's
odometry and pulled toward the estimate by at most a bounded correction a step, so a change of hypothesis is
crossed over several steps and reported as an event instead of teleporting the answer.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from slamcore.models.motion import integrate, wrap_angle


@dataclass(frozen=True)
class PoseEstimate:
    """A pose (x, y, theta), its covariance (3 x 3, or None where not computed) and the share of the weight it
    stands for."""

    pose: np.ndarray
    cov: np.ndarray | None
    share: float


def normalised_weights(log_weight: np.ndarray) -> np.ndarray:
    w = np.exp(np.asarray(log_weight, float) - np.max(log_weight))
    return w / w.sum()


def weighted_mean(pose: np.ndarray, w: np.ndarray) -> np.ndarray:
    """The weighted mean (circular for the heading) of poses whose weights `w` sum to one."""
    th = np.arctan2(w @ np.sin(pose[:, 2]), w @ np.cos(pose[:, 2]))
    return np.array([w @ pose[:, 0], w @ pose[:, 1], wrap_angle(th)])


def weighted_mean_pose(pose: np.ndarray, log_weight: np.ndarray) -> np.ndarray:
    """The weighted mean pose of particles given their log weights (circular mean for the heading)."""
    return weighted_mean(pose, normalised_weights(log_weight))


def weighted_pose(pose: np.ndarray, w: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The weighted mean and covariance (heading differences wrapped) of poses whose weights `w` sum to one."""
    mean = weighted_mean(pose, w)
    d = pose - mean
    d[:, 2] = wrap_angle(d[:, 2])
    cov = (d * w[:, None]).T @ d
    return mean, 0.5 * (cov + cov.T)


CLUSTER_IMAGE = 1 << 22  # cells: `clusters` labels an image of the occupied cells up to this many, else a graph


def clusters(xy: np.ndarray, link: float) -> np.ndarray:
    """A cluster label for each position: positions fall in square cells of side `link`, and occupied cells that
    touch (8-neighbourhood) form one cluster, so particles closer than `link` always share a cluster and a gap
    wider than 2 sqrt(2) `link` always separates two. Labels count from 0 in the order of each cluster's first
    cell, cells ordered by x, then y."""
    cells = np.floor(np.asarray(xy, float) / link).astype(np.int64)
    if not len(cells):
        return np.zeros(0, np.int64)
    low = cells.min(axis=0)
    span = cells.max(axis=0) - low + 1
    if int(span[0] + 2) * int(span[1] + 2) > CLUSTER_IMAGE:
        return _linked_cells(cells)
    import cv2

    c = cells - low + 1  # a row of empty cells around: no wrap at the edges
    image = np.zeros((span[0] + 2, span[1] + 2), np.uint8)  # rows x, columns y: raster order is x, then y
    image[c[:, 0], c[:, 1]] = 1
    n, labels = cv2.connectedComponents(image, connectivity=8, ltype=cv2.CV_32S)
    label = labels[c[:, 0], c[:, 1]]
    first = np.full(n, np.iinfo(np.int64).max)  # each cluster's first cell, raster order (the background: last)
    np.minimum.at(first, label, c[:, 0] * image.shape[1] + c[:, 1])
    _, rank = np.unique(first, return_inverse=True)  # the firsts are distinct cells: their order is the labels'
    return rank.reshape(-1)[label]


def _linked_cells(cells: np.ndarray) -> np.ndarray:
    """`clusters` over a graph of the occupied cells (union-find), for particles spread too far for an image."""
    keys, index = np.unique(cells, axis=0, return_inverse=True)
    index = index.reshape(-1)
    parent = list(range(len(keys)))

    def root(i: int) -> int:
        while parent[i] != i:
            parent[i] = parent[parent[i]]
            i = parent[i]
        return i

    where = {(int(a), int(b)): i for i, (a, b) in enumerate(keys)}
    for i, (a, b) in enumerate(keys):
        for da in (-1, 0, 1):
            for db in (-1, 0, 1):
                j = where.get((int(a) + da, int(b) + db))
                if j is not None:
                    ri, rj = root(i), root(j)
                    if ri != rj:
                        parent[max(ri, rj)] = min(ri, rj)
    roots = np.array([root(i) for i in range(len(keys))])
    _, label = np.unique(roots, return_inverse=True)  # roots are each cluster's first cell: rank them
    return label.reshape(-1)[index]


def one_cluster(low: np.ndarray, high: np.ndarray, link: float) -> bool:
    """Whether positions within the box [low, high] (x, y) form one cluster of `clusters`: they span at most two
    cells of side `link` on each axis, so every occupied cell touches every other."""
    return bool(np.all(np.floor(np.asarray(high) / link) - np.floor(np.asarray(low) / link) <= 1))


def dominant_cluster(pose: np.ndarray, log_weight: np.ndarray, link: float) -> PoseEstimate:
    """The weighted mean and covariance of the cluster (`clusters`) that holds the most weight."""
    pose = np.asarray(pose, float)
    w = normalised_weights(log_weight)
    if one_cluster(pose[:, :2].min(0), pose[:, :2].max(0), link):
        share = float(w.sum())
        mean, cov = weighted_pose(pose, w / share)
        return PoseEstimate(mean, cov, share)
    label = clusters(pose[:, :2], link)
    mass = np.bincount(label, weights=w)
    inside = label == int(np.argmax(mass))
    share = float(w[inside].sum())
    mean, cov = weighted_pose(pose[inside], w[inside] / share)
    return PoseEstimate(mean, cov, share)


@dataclass(frozen=True)
class ParticleSummary:
    """What the estimate and the health check need of the particle set, reduced where the particles are (a device
    backend's `Backend.particle_summary`), so that a step reads back a few hundred bytes instead of every pose and
    log weight: the weights' moments about a reference pose (particle 0's), the box the poses span about it, the
    number of non-finite log weights or poses, and the highest-weight particle.

    `sums` are the weighted sums (w = exp(lw - max lw)) of (1, ex, ey, eth, ex ex, ex ey, ey ey, ex eth, ey eth,
    eth eth, sin th, cos th), e = pose - ref with eth wrapped; `low`, `high` the box of e; `best` numpy's argmax of
    the log weights."""

    ref: np.ndarray
    sums: np.ndarray
    low: np.ndarray
    high: np.ndarray
    bad: int
    best: int

    @classmethod
    def of(cls, pose: np.ndarray, log_weight: np.ndarray) -> ParticleSummary:
        """The summary computed on the host, in float64 (what a device backend's reduction stands for)."""
        pose, lw = np.asarray(pose, float), np.asarray(log_weight, float)
        ok = np.isfinite(lw) & np.all(np.isfinite(pose), axis=1)
        ref = pose[0].copy()
        p, v = pose[ok], lw[ok]
        w = np.exp(v - v.max()) if len(v) else v
        e = p - ref
        e[:, 2] = wrap_angle(e[:, 2])
        terms = np.stack([np.ones(len(p)), e[:, 0], e[:, 1], e[:, 2], e[:, 0] ** 2, e[:, 0] * e[:, 1], e[:, 1] ** 2,
                          e[:, 0] * e[:, 2], e[:, 1] * e[:, 2], e[:, 2] ** 2, np.sin(p[:, 2]), np.cos(p[:, 2])], 1)
        best = int(np.flatnonzero(ok)[np.argmax(v)]) if len(v) else -1
        return cls(ref, w @ terms, e.min(0, initial=np.inf), e.max(0, initial=-np.inf), int((~ok).sum()), best)

    def estimate(self, link: float) -> PoseEstimate | None:
        """`dominant_cluster`'s answer when the box shows that the particles form one cluster (`one_cluster`) and
        their headings span less than a quarter turn (so no difference from the mean wraps, and the moments about
        the reference give the covariance); None otherwise (the caller clusters the particles themselves)."""
        one = one_cluster(self.ref[:2] + self.low[:2], self.ref[:2] + self.high[:2], link)
        if self.bad or not one or self.high[2] - self.low[2] >= np.pi / 2 or not self.sums[0] > 0:
            return None
        S = self.sums / self.sums[0]
        _, ex, ey, et, xx, xy, yy, xt, yt, tt, sn, cs = S
        th = np.arctan2(sn, cs)
        c = wrap_angle(th - self.ref[2])  # the circular mean about the reference
        a = np.array([ex, ey])
        cov = np.empty((3, 3))
        cov[:2, :2] = np.array([[xx, xy], [xy, yy]]) - np.outer(a, a)
        cov[2, :2] = cov[:2, 2] = np.array([xt, yt]) - a * et
        cov[2, 2] = tt - 2 * c * et + c * c
        mean = np.array([self.ref[0] + ex, self.ref[1] + ey, wrap_angle(th)])
        return PoseEstimate(mean, cov, 1.0)

    def mean_pose(self) -> np.ndarray | None:
        """`weighted_mean_pose` of the particles from the sums (x and y the reference plus the mean offsets, the
        heading the circular mean); None when a particle is not finite or no weight is positive."""
        if self.bad or not self.sums[0] > 0:
            return None
        s = self.sums
        return np.array([self.ref[0] + s[1] / s[0], self.ref[1] + s[2] / s[0], wrap_angle(np.arctan2(s[10], s[11]))])

    def spread(self, pose: np.ndarray) -> float:
        """An upper bound of the particles' largest distance from `pose` (the box's farthest corner)."""
        d = np.maximum(np.abs(self.ref[:2] + self.low[:2] - pose[:2]), np.abs(self.ref[:2] + self.high[:2] - pose[:2]))
        return float(np.hypot(*d))


@dataclass
class BoundedFollow:
    """The continuous estimate: each step the previous answer moved by the step's odometry (ds, dth as
    `slamcore.models.motion.integrate` takes them), then pulled toward the raw estimate by its position difference
    shortened to at most `max_step_m` and its heading difference (wrapped) clipped to `max_step_rad`. Where
    neither bound is hit the answer is the raw estimate itself, bit for bit; the first step's answer is the raw
    one. Since the odometry moves it by exactly the dead reckoning's step length, the answer moves at most
    `max_step_m` further than the dead reckoning in one step (`metrics.max_jump`)."""

    max_step_m: float
    max_step_rad: float
    pose: np.ndarray | None = None
    lagging: bool = field(default=False)  # the last step hit a bound (a catch-up in progress)

    def follow(self, raw: np.ndarray, ds: np.ndarray, dth: np.ndarray) -> tuple[np.ndarray, dict | None]:
        """This step's answer given the raw estimate and the step's odometry, and, at the first step of a
        catch-up (a bound hit where the step before hit none), the jump the raw estimate would have made
        (`jump_m`, `jump_deg`: its difference from the carried answer)."""
        raw = np.asarray(raw, float)
        if self.pose is None:
            self.pose = raw.copy()
            return self.pose.copy(), None
        carried = integrate(self.pose, ds, dth)
        d = raw[:2] - carried[:2]
        dist, dth_raw = float(np.hypot(*d)), float(wrap_angle(raw[2] - carried[2]))
        hit = dist > self.max_step_m or abs(dth_raw) > self.max_step_rad
        if not hit:
            self.pose, self.lagging = raw.copy(), False
            return self.pose.copy(), None
        xy = carried[:2] + (d * (self.max_step_m / dist) if dist > self.max_step_m else d)
        th = wrap_angle(carried[2] + np.clip(dth_raw, -self.max_step_rad, self.max_step_rad))
        event = None if self.lagging else {"jump_m": dist, "jump_deg": float(np.degrees(abs(dth_raw)))}
        self.pose, self.lagging = np.array([xy[0], xy[1], th]), True
        return self.pose.copy(), event


__all__ = ["BoundedFollow", "ParticleSummary", "PoseEstimate", "clusters", "dominant_cluster", "normalised_weights",
           "one_cluster", "weighted_mean", "weighted_mean_pose", "weighted_pose"]
