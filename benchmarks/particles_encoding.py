"""Encoding a 4096-pose foxglove.PosesInFrame: protobuf objects against slamcore's numpy wire layout.

    python benchmarks/particles_encoding.py [--poses 4096] [--repeats 20]
"""

from __future__ import annotations

import argparse
import timeit

import numpy as np
from foxglove_schemas_protobuf.PosesInFrame_pb2 import PosesInFrame

from slamcore.record.foxglove import planar_pose, poses_in_frame, stamp


def with_protobuf(poses: np.ndarray) -> bytes:
    return PosesInFrame(timestamp=stamp(1.0), frame_id="map", poses=[planar_pose(p) for p in poses]).SerializeToString()


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--poses", type=int, default=4096)
    ap.add_argument("--repeats", type=int, default=20)
    args = ap.parse_args()
    poses = np.random.default_rng(0).normal(0, 5, (args.poses, 3))
    assert PosesInFrame.FromString(with_protobuf(poses)) == PosesInFrame.FromString(poses_in_frame(1.0, poses))
    for name, fn in (("protobuf objects", with_protobuf), ("numpy wire layout", lambda p: poses_in_frame(1.0, p))):
        t = min(timeit.repeat(lambda fn=fn: fn(poses), number=1, repeat=args.repeats))
        print(f"{name:<20}{t * 1e3:8.2f} ms for {args.poses} poses ({t / args.poses * 1e6:.2f} us a pose)")


if __name__ == "__main__":
    main()
