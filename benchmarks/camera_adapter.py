"""Speed of the camera adapter on KITTI frames (1226 x 370): FAST detection, and matching of 100 landmarks.

    python benchmarks/camera_adapter.py [--repeats 30] [--json FILE]

Frame 0 starts 100 landmarks; on frame 1 each is predicted where it was with a 5 px sigma (so the 3-sigma window
holds its corner and its neighbours), and the adapter detects and matches. Prints the median and 90th percentile
over the repeats of detection alone and of the whole observe (detection, patches, matching, new landmarks).
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import time
from pathlib import Path
from types import SimpleNamespace

import cv2
import numpy as np
from slamcore_camera import features
from slamcore_camera.adapter import CameraSensor, CameraSensorOptions

from slamcore.config import load_config
from slamcore.sensor import Prediction

DATA = Path(os.environ.get("SLAMCORE_DATA", "../shared/datasets"))
SEQ = DATA / "kitti-odometry-snippets" / "seq06_frames000-050" / "image_0"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=30)
    ap.add_argument("--json")
    args = ap.parse_args()
    cfg = load_config("configs/kitti.yaml", [f"source.path={SEQ.parent}"])
    frames = [cv2.imread(str(SEQ / f"{i:06d}.png"), cv2.IMREAD_GRAYSCALE) for i in (0, 1)]
    opts = CameraSensorOptions(**{**cfg.sensor.model_dump(), "new_per_image": 100})
    o = opts
    det, whole, matched = [], [], []
    for _ in range(args.repeats):
        s = CameraSensor(opts, SimpleNamespace(measurement=cfg.measurement))
        first = s.observe(SimpleNamespace(raw={"camera": frames[0]}), lambda: None)
        pred = Prediction(first.ids, first.z, np.tile(np.eye(2) * 25.0, (len(first.ids), 1, 1)))
        t0 = time.perf_counter()
        features.detect(frames[1], o.fast_threshold, o.nonmax, o.max_corners, o.grid, o.patch_half)
        t1 = time.perf_counter()
        out = s.observe(SimpleNamespace(raw={"camera": frames[1]}), lambda pred=pred: pred)
        t2 = time.perf_counter()
        det.append(t1 - t0)
        whole.append(t2 - t1)
        matched.append(int(np.isin(out.ids, first.ids).sum()))
    row = {"image": list(frames[1].shape[::-1]), "landmarks": len(first.ids), "matched": int(np.median(matched)),
           "detect_ms_median": 1e3 * float(np.median(det)), "detect_ms_p90": 1e3 * float(np.percentile(det, 90)),
           "observe_ms_median": 1e3 * float(np.median(whole)), "observe_ms_p90": 1e3 * float(np.percentile(whole, 90)),
           "repeats": args.repeats, "machine": platform.processor() or platform.machine(), "cv2": cv2.__version__,
           "date": time.strftime("%Y-%m-%d")}
    print(f"{'image':>10} {'landmarks':>9} {'matched':>7} {'detect ms (med/p90)':>20} {'observe ms (med/p90)':>21}")
    print(f"{'x'.join(map(str, row['image'])):>10} {row['landmarks']:>9} {row['matched']:>7} "
          f"{row['detect_ms_median']:>12.2f} / {row['detect_ms_p90']:<6.2f} "
          f"{row['observe_ms_median']:>12.2f} / {row['observe_ms_p90']:<6.2f}")
    if args.json:
        Path(args.json).write_text(json.dumps(row, indent=1) + "\n")


if __name__ == "__main__":
    main()
