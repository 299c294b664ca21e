"""The one evaluation of a run: `RunSummary` (summary.json's schema) from the trajectory, the ground truth or
reference, the map and the best particle's path.

The `Evaluator` is the core's own sink, first of a run's sinks: each step it keeps the estimate, dead reckoning,
the true pose, the best path's history (under `output.best_path`) and the rendered truth of a camera's matches;
`result()` turns them into a `RunSummary` and the run's trajectories. Every key is in every summary: `null`
where the source gives no truth.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from slamcore import metrics
from slamcore.blocks import BLOCK_NAMES
from slamcore.boundary import PluginError, describe, source_call, unexpected
from slamcore.metrics import apply_se2, ate_rmse, map_rmse
from slamcore.models.motion import wrap_angle
from slamcore.results import (
    WELL_SEEN,
    WITHIN_M,
    AtReference,
    BlockStats,
    ParticleView,
    RunResult,
    RunSummary,
    StepRecord,
)
from slamcore.scheduler import ONE_CALL, READBACK
from slamcore.sensor import RenderedTruth
from slamcore.sources import POINTS
from slamcore.state import FREE


def median_ms(values: list[float]) -> float:
    return float(np.median(values) * 1e3) if values else 0.0


class PathHistory:
    """Every particle's pose and FB5 ancestor per step, to follow the final best particle back to the start: its
    path is one consistent hypothesis, where the weighted mean of the poses jumps when the particles disagree."""

    def __init__(self) -> None:
        self.poses: list[np.ndarray] = []
        self.ancestors: list[np.ndarray] = []

    def add(self, pose: np.ndarray, ancestor: np.ndarray) -> None:
        self.poses.append(np.array(pose, float, copy=True))
        self.ancestors.append(np.array(ancestor, np.int64, copy=True))

    def path(self, particle: int) -> np.ndarray:
        """The path (steps, 3) of `particle` after the last step."""
        out = np.zeros((len(self.poses), 3))
        for k in range(len(self.poses) - 1, -1, -1):
            out[k] = self.poses[k][particle]
            particle = int(self.ancestors[k][particle])
        return out


def at_reference(t: np.ndarray, est: np.ndarray, ref: tuple[np.ndarray, np.ndarray],
                 point: tuple[float, float]) -> AtReference:
    """The reference fixes inside the estimate's times and the estimate at `point` interpolated there."""
    t_ref, xy_ref = ref
    inside = (t_ref >= t[0]) & (t_ref <= t[-1])
    return AtReference(t_ref[inside], xy_ref[inside], metrics.pose_at(t, metrics.body_point(est, point),
                                                                      t_ref[inside]), tuple(point))


def reference_accuracy(t: np.ndarray, est: np.ndarray, dr: np.ndarray, ref: tuple[np.ndarray, np.ndarray],
                       align: bool, point: tuple[float, float] = (0.0, 0.0)
                       ) -> tuple[dict[str, Any], AtReference | None, np.ndarray | None]:
    """ATE of the estimate and of dead reckoning against a reference sampled at its own times (GPS) that measures
    the vehicle-fixed `point` (after SE(2) alignment when `align`), the estimate's ATE after alignment either way,
    what was compared (`AtReference`), and the alignment (estimate's frame -> reference's)."""
    scored = at_reference(t, est, ref, point)
    if not len(scored.t):
        return {}, None, None
    truth = np.column_stack([scored.truth, np.zeros(len(scored.t))])

    def fitted(poses: np.ndarray) -> tuple[np.ndarray, np.ndarray | None]:
        T = metrics.align_se2(poses, truth) if len(poses) >= 2 else None
        return (apply_se2(T, poses) if T is not None else poses), T

    aligned, T = fitted(scored.estimate)
    scored.alignment = T
    dr_at = at_reference(t, dr, ref, point).estimate  # dead reckoning at the same fixes, aligned on its own
    dr_at = fitted(dr_at)[0] if align else dr_at
    fields = {"ate_rmse_m": ate_rmse(aligned if align else scored.estimate, truth),
              "dead_reckoning_ate_rmse_m": ate_rmse(dr_at, truth), "ate_aligned": align}
    if T is not None:
        fields["ate_se2_aligned_rmse_m"] = ate_rmse(aligned, truth)
    return fields, scored, T


def well_seen_accuracy(particles: ParticleView, existence_initial: int, err: np.ndarray) -> dict[str, Any]:
    """How many of the best particle's landmarks were observed more than WELL_SEEN times (its existence counter
    counts them), and which share of those lies within WITHIN_M of the true landmark; `err` is each landmark's
    distance to the one it is matched to (`metrics.map_errors`, NaN for none)."""
    f = particles.fetch_particle(particles.best_particle(), "lm_exist", "lm_id")
    exist = f["lm_exist"][f["lm_id"] != FREE]
    well = (exist - existence_initial + 1 > WELL_SEEN) & np.isfinite(err)
    if not well.any():
        return {}
    return {"map_well_seen": int(well.sum()), "map_well_seen_within": float(np.mean(err[well] <= WITHIN_M))}


def pose_nees(est: np.ndarray, truth: np.ndarray, covs: list[np.ndarray | None]) -> np.ndarray:
    """The NEES of every step with a covariance; a step whose covariance is singular to float64 precision (every
    particle a copy of one) is left out."""
    keep = [k for k, c in enumerate(covs) if c is not None]
    if not keep:
        return np.zeros(0)
    e = est[keep] - truth[keep]
    e[:, 2] = wrap_angle(e[:, 2])
    lam, vec = np.linalg.eigh(np.array([covs[k] for k in keep]))
    ok = lam[:, 0] > 1e-12 * np.maximum(lam[:, -1], 1e-300)
    proj = np.einsum("kij,ki->kj", vec[ok], e[ok])
    return np.sum(proj**2 / lam[ok], 1)


def timing_figures(stats: dict[str, BlockStats]) -> dict[str, Any]:
    """The summary's per-block figures from the scheduler's records: each block's median over the steps it ran
    on its own, and ONE_CALL's over the steps whose blocks went in one call (`Backend.compute_step`)."""
    blocks = [*BLOCK_NAMES, *((ONE_CALL,) if ONE_CALL in stats else ())]
    rows = [*blocks, READBACK]
    per_block = {b: int(sum(stats[b].transfer_bytes)) for b in rows}
    return {"block_ms": {b: median_ms(stats[b].compute_s) for b in blocks},
            "block_steps": {b: len(stats[b].compute_s) for b in blocks},
            "transfer_ms": {b: median_ms(stats[b].transfer_s) for b in rows},
            "transfer_bytes": sum(per_block.values()), "transfer_bytes_by_block": per_block}


def _aligned_ate(est: np.ndarray, truth: np.ndarray) -> float:
    """The ATE after the trajectory's own best SE(2) alignment to the truth (evo's `-a`)."""
    return ate_rmse(apply_se2(metrics.align_se2(est, truth), est), truth)


class Evaluator:
    """The core's sink of what the summary needs, kept step by step."""

    def __init__(self, session) -> None:
        self.session = session
        self.cfg = session.config
        self.times: list[float] = []
        self.poses: list[np.ndarray] = []
        self.truth: list[np.ndarray] = []
        self.dr: list[np.ndarray] = []
        self.covs: list[np.ndarray | None] = []
        #: the first of the end-of-run source hooks (landmarks, landmark_ids, reference) that failed in `result`
        self.failure: PluginError | None = None
        self.history = PathHistory() if self.cfg.output.best_path else None
        self.rendered = RenderedTruth()
        self.observations = self.resamples = self.drops = self.changes = 0
        self.raw: list[np.ndarray] = []  # under filter.estimate_follow: the estimate before it was followed

    def reads_particles(self, step: int) -> bool:
        """Whether `on_step` reads the particle set (every step under output.best_path), as `Sink.reads_particles`."""
        return self.history is not None

    def on_step(self, record: StepRecord) -> None:
        """One step into the figures, all or nothing: the fields it downloads (the best path's poses and ancestors,
        checked at the boundary) are fetched first, so a backend refused there leaves no step half recorded."""
        step = record.step
        kept = record.particles.fetch("pose", "ancestor") if self.history is not None else None
        self.times.append(step.t)
        self.poses.append(np.asarray(record.pose, float))
        self.covs.append(record.pose_cov)
        self.dr.append(np.asarray(record.dead_reckoning, float).copy())
        if step.truth is not None:
            self.truth.append(np.asarray(step.truth, float))
        if record.observations is not None and POINTS in step.raw:
            self.rendered.update(step.raw[POINTS], record.observations)
        self.observations += record.inputs.K
        self.resamples += bool(record.outputs.get("resampled"))
        self.drops += int(record.outputs.get("map_drops", 0))
        if record.pose_raw is not None:
            self.raw.append(np.asarray(record.pose_raw, float))
        self.changes += sum(e.get("kind") == "hypothesis_change" for e in record.events)
        if kept is not None:
            self.history.add(kept["pose"], kept["ancestor"])

    def _hook(self, source, hook: str):
        """An end-of-run source hook through `slamcore.boundary.source_call` (contained, its return checked). One
        that fails gives None and is kept as `failure`, so the summary is still built, holding the error, and the
        sinks finish with it before the run raises it (`slamcore.run`)."""
        try:
            return source_call(source, hook)
        except PluginError as exc:
            self.failure = self.failure or exc
            return None

    def _map_figures(self, fields: dict[str, Any], particles: ParticleView, align, has_poses: bool):
        """The map's figures (map_rmse_m and the rest) into `fields`, the best particle's map paired with the truth
        once for all of them; returns the true landmarks (None where the source has none)."""
        session, cfg, source = self.session, self.cfg, self.session.source
        true_lm, true_ids = self._hook(source, "landmarks"), self._hook(source, "landmark_ids")
        if true_lm is not None and true_ids is None and self.failure is not None:
            true_lm = None
        by_id = cfg.filter.association.method == "known"  # the map's ids are the survey's only then
        if self.rendered.points:
            true_ids, true_lm = self.rendered.landmarks()
            by_id = True  # the truth is keyed by the sensor's own ids
            fields["matches"] = self.rendered.matches
            fields["matches_correct"] = (self.rendered.correct / self.rendered.matches if self.rendered.matches
                                         else None)
        if true_lm is not None and has_poses:
            mean, _, ids = particles.best_map()
            moved = None
            if align is not None and mean.shape[1] == 2:
                moved = apply_se2(align, np.column_stack([mean[:, :2], np.zeros(len(mean))]))[:, :2]
            # one pairing of mapped to surveyed landmarks for every map figure (by position: on the aligned map)
            err = metrics.map_errors(ids, mean, true_ids, true_lm, by_id=by_id, match_at=moved)
            paired = np.isfinite(err)
            rmse, matched = (float(np.sqrt(np.mean(err[paired] ** 2))), int(paired.sum())) if paired.any() \
                else (None, 0)
            fields["map_rmse_m"], fields["map_landmarks"] = rmse, matched
            if moved is not None and matched:
                fields["map_se2_aligned_rmse_m"] = map_rmse(ids, moved, true_ids, true_lm, by_id=by_id,
                                                            match_at=moved)[0]
            fields.update(well_seen_accuracy(particles, session.spec.existence_initial, err))
        return true_lm

    def _raw_figures(self, t: np.ndarray, dr: np.ndarray, truth: np.ndarray | None, ref) -> dict[str, Any]:
        """Under filter.estimate_follow: the estimate before it was followed, scored as the answer is (against
        the truth, or the source's reference where it has one), so one run shows what following changed."""
        if not self.raw or len(self.raw) != len(self.times):
            return {}
        raw = np.array(self.raw).reshape(-1, 3)
        out: dict[str, Any] = {"raw_max_jump_m": metrics.max_jump(raw, dr), "hypothesis_changes": self.changes}
        if truth is not None:
            out["raw_ate_rmse_m"] = ate_rmse(raw, truth)
            if len(raw) >= 2:
                out["raw_ate_se2_aligned_rmse_m"] = _aligned_ate(raw, truth)
        if ref is not None and len(raw) > 1:
            source = self.session.source
            found = reference_accuracy(t, raw, dr, ref, source.align_reference, source.reference_point)[0]
            out.update({f"raw_{k}": found[k] for k in ("ate_rmse_m", "ate_se2_aligned_rmse_m") if k in found})
        return out

    def result(self, wall_s: float, interrupted: bool = False, error: str | None = None) -> RunResult:
        """The summary and trajectories of the steps seen so far."""
        session, cfg = self.session, self.cfg
        particles = session.particles
        t = np.array(self.times)
        est = np.array(self.poses).reshape(-1, 3)
        dr = np.array(self.dr).reshape(-1, 3)
        truth = np.array(self.truth).reshape(-1, 3) if self.truth and len(self.truth) == len(est) else None
        fields: dict[str, Any] = {
            "steps": len(est), "particles": cfg.filter.particles, "seed": cfg.seed,
            "backends": {b: cfg.backends.for_block(b) for b in BLOCK_NAMES}, "observations": self.observations,
            "wall_s": wall_s, "interrupted": interrupted, "error": error, "max_jump_m": metrics.max_jump(est, dr),
            "resamples": self.resamples, "map_drops": self.drops, **timing_figures(session.scheduler.stats),
            "chunks": session.scheduler.chunks, "chunk_steps": session.scheduler.chunk_steps,
            "chunks_declined": session.scheduler.chunks_declined}
        align = None  # the SE(2) transform from the estimate's frame to the truth's
        if truth is not None and len(est):
            fields["ate_rmse_m"] = ate_rmse(est, truth)
            fields["dead_reckoning_ate_rmse_m"] = ate_rmse(dr, truth)
            nees = pose_nees(est, truth, self.covs)
            if len(nees):
                fields["pose_nees_mean"], fields["pose_nees_median"] = float(nees.mean()), float(np.median(nees))
            if len(est) >= 2:
                align = metrics.align_se2(est, truth)
                fields["ate_se2_aligned_rmse_m"] = ate_rmse(apply_se2(align, est), truth)
        best = None
        if self.history is not None and self.history.poses:
            best = self.history.path(particles.best_particle())
            if truth is not None:
                fields["best_path_ate_rmse_m"] = ate_rmse(best, truth)
                if len(best) >= 2:
                    fields["best_path_se2_aligned_rmse_m"] = _aligned_ate(best, truth)
        source, scored, true_lm = session.source, None, None
        try:  # scores against the source's truth; a failure here is the run's error, and the summary is still made
            ref = self._hook(source, "reference")
            if ref is not None and len(est) > 1:
                found, scored, align = reference_accuracy(t, est, dr, ref, source.align_reference,
                                                          source.reference_point)
                fields.update(found)
                if best is not None and found:
                    best_fields, _, _ = reference_accuracy(t, best, dr, ref, source.align_reference,
                                                           source.reference_point)
                    fields["best_path_ate_rmse_m"] = best_fields["ate_rmse_m"]
                    fields["best_path_se2_aligned_rmse_m"] = best_fields.get("ate_se2_aligned_rmse_m")
            fields.update(self._raw_figures(t, dr, truth, ref))
            if align is not None:
                fields["alignment_rotation_deg"] = float(np.degrees(align[2]))
            true_lm = self._map_figures(fields, particles, align, has_poses=len(est) > 0)
        except Exception as exc:
            self.failure = self.failure or PluginError(
                f"scoring the run against {describe(source, 'source')}'s truth failed: {unexpected(exc)}")
        if self.failure is not None and fields["error"] is None:
            fields["error"] = str(self.failure)
        return RunResult(RunSummary(**fields), t, est, dr, truth, best, true_lm, particles,
                         dict(session.scheduler.stats), scored)


def summary_markdown() -> str:
    """docs/summary.md: summary.json's keys and its JSON schema, from `RunSummary` (a test keeps the page equal)."""
    import json

    rows = ["| key | type | meaning |", "|---|---|---|"]
    schema = RunSummary.model_json_schema(by_alias=True)
    for key, prop in schema["properties"].items():
        types = [a.get("type", "object") for a in prop.get("anyOf", [prop])]
        kind = " or ".join("null" if k == "null" else k for k in types)
        rows.append(f"| `{key}` | {kind} | {prop.get('description', '')} |")
    return "\n\n".join([
        "# summary.json",
        "Every run writes `summary.json` (and the same JSON into its MCAP log's `slamcore.summary` metadata): the "
        "dump of `slamcore.evaluate.RunSummary`, with one schema for every source. Every key is always there; a "
        "figure the source gives no truth for is `null`. Generated by `python -m slamcore.evaluate`.",
        "\n".join(rows), *_smoothed_markdown(), "## JSON schema",
        "```json\n" + json.dumps(schema, indent=1) + "\n```"]) + "\n"


def _smoothed_markdown() -> list[str]:
    """summary.md's section on the `smoothed` block `slamcore smooth` adds (`slamcore.smoothed_fields`)."""
    from slamcore.smoothed_fields import SMOOTHED_FIELDS

    rows = ["| key | meaning |", "|---|---|", *(f"| `{k}` | {v} |" for k, v in SMOOTHED_FIELDS.items())]
    return ["## `smoothed`",
            "`slamcore smooth RUN_DIR` adds a `smoothed` block to the run's summary.json (not part of `RunSummary`: "
            "a run does not write it): the figures of the run's factor graph solved on its own associations "
            "(docs/architecture.md, \"The smoother on the filter's associations\").", "\n".join(rows)]


if __name__ == "__main__":
    print(summary_markdown(), end="")


__all__ = ["AtReference", "Evaluator", "PathHistory", "RunSummary", "reference_accuracy", "summary_markdown"]
