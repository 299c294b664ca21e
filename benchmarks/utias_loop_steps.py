"""The numpy loop of benchmarks/pythonrobotics_utias.py alone, for an instruction count: UTIAS robot 1's first 300 s
at 100 particles, 50 steps to warm up, then `STEPS` steps through `Session.step`. Under callgrind, the difference of
two step counts over their difference is the instructions a step, start-up left out:

    valgrind --tool=callgrind python benchmarks/utias_loop_steps.py 20    (then 120)
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).parent))
from pythonrobotics_utias import log_steps  # noqa: E402

from slamcore.session import Session  # noqa: E402


def main() -> None:
    n = int(sys.argv[1]) if len(sys.argv) > 1 else 100
    cfg, steps = log_steps(300, 100)
    session = Session(cfg)
    for k, step in steps[:50]:
        session.step(k, step)
    t = time.process_time()
    for k, step in steps[50:50 + n]:
        session.step(k, step)
    print(f"{1e3 * (time.process_time() - t) / n:.3f} ms a step (CPU time)")
    session.close()


if __name__ == "__main__":
    main()
