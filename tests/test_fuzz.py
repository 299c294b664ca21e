"""Seeded random mutations of configs, TUM files, CARMEN logs and MCAP logs (tests/fuzz.py): every one ends with
exit 0, 1 or 2, at most one error line, no traceback and no half-written output folder. 400 cases, at most 90 s."""

import collections

from fuzz import Fuzzer, run_cases

CASES = 400
BUDGET_S = 90


def test_random_bad_inputs_end_cleanly(tmp_path):
    outcomes = run_cases(Fuzzer(tmp_path), range(CASES), BUDGET_S)
    bad = [f"seed {o.case.seed} ({o.case.kind}, {o.case.mutation}): {o.problem}: {o.stderr.strip()[-300:]}"
           for o in outcomes if o.problem]
    assert not bad, "\n".join(bad)
    kinds = collections.Counter(o.case.kind for o in outcomes)
    assert len(outcomes) >= CASES // 2 and all(kinds[k] >= 20 for k in ("config", "tum", "carmen", "mcap")), kinds
    refused = collections.Counter(o.case.kind for o in outcomes if o.code)
    assert all(refused[k] > 0 for k in kinds)  # the mutations reach the checks, not only harmless bytes
