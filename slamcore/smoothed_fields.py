"""The keys of summary.json's `smoothed` block, which `slamcore smooth` adds (slamcore.smooth), with their
meanings: docs/summary.md lists them (`slamcore.evaluate.summary_markdown`)."""

#: summary.json's `smoothed` block (`slamcore smooth`; not RunSummary's: a run does not write it), key: meaning.
#: docs/summary.md lists it (`slamcore.evaluate.summary_markdown`).
SMOOTHED_FIELDS = {
    "ate_rmse_m": "the smoothed trajectory's ATE RMSE [m] against the run's truth, or against its GPS reference as the "
                  "run scores it (aligned where `ate_aligned`); null without either",
    "ate_aligned": "whether `ate_rmse_m` is after the alignment to a reference in its own frame (GPS)",
    "ate_se2_aligned_rmse_m": "the smoothed ATE RMSE [m] after an SE(2) alignment to the truth or reference",
    "map_rmse_m": "the smoothed map's RMSE [m] against the survey (by id under known association, else by "
                  "position); absent where the source has no survey",
    "map_landmarks": "how many smoothed landmarks `map_rmse_m` scores; absent without a survey",
    "map_se2_aligned_rmse_m": "the smoothed map's RMSE [m] after the trajectory's SE(2) alignment; absent without a "
                              "survey",
    "rel_trans_m": "with `--relations FILE` (ACES): the mean translational relation error [m] (Kuemmerle et al. "
                   "2009, `slamcore.metrics.relations_errors`) of trajectory_smoothed.tum; absent without",
    "rel_rot_deg": "with `--relations FILE`: the mean rotational relation error [deg]; absent without",
    "relations": "with `--relations FILE`: how many relations lie in the run's time span; absent without",
    "filter": "the filter's own `ate_rmse_m`, `ate_aligned` and `ate_se2_aligned_rmse_m`, scored the same way, and "
              "its `rel_trans_m`, `rel_rot_deg` and `relations` with `--relations`",
    "poses": "the smoothed poses, one a step, as trajectory_smoothed.tum holds them (the graph holds the initial "
             "pose's besides)",
    "landmarks": "the graph's landmarks: the ids of /slam/association_ids with a matched or new observation",
    "measurements": "the graph's bearing-range factors: the matched and new observations",
    "iterations": "Levenberg-Marquardt's iterations",
    "initial_error": "the graph's error at the filter's estimate (GTSAM's 0.5 sum of squared whitened residuals)",
    "final_error": "the graph's error at the solution",
    "solve_s": "the wall time [s] to build and solve the graph",
    "overrides": "the `--set key=value` changes to the recorded models the smoother used",
}
