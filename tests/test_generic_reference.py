"""The reference's generic (batched-matrix) path, which runs the camera, against its component path on
range-bearing: the same equations, written twice, must agree to float64 rounding on every conformance case."""

import numpy as np
import pytest

from slamcore.conformance import make_cases
from slamcore.reference import associate, estimate, generic, proposal

CASES = [c for c in make_cases(seed=4) if not c.name.startswith("camera")]  # the component path is range-bearing's


@pytest.mark.parametrize("case", CASES, ids=[c.name for c in CASES])
def test_generic_blocks_match_the_component_blocks(case):
    for component, batched in ((associate.run, generic.associate), (proposal.run, generic.proposal),
                               (estimate.run, generic.estimate)):
        a, b = case.after_assoc.copy(), case.after_assoc.copy()
        if component is associate.run:  # association starts from FB1's output, before any assoc was made
            a["assoc"][:] = -2
            b["assoc"][:] = -2
        ra, rb = component(case.spec, a, case.inputs), batched(case.spec, b, case.inputs)
        assert ra == rb
        for name, x in a.arrays.items():
            np.testing.assert_allclose(b[name], x, rtol=1e-9, atol=1e-11, err_msg=f"{component.__module__} {name}")
