"""The conformance suite passes for the reference against itself and fails, naming the block, for a broken one."""


import numpy as np
import pytest

from slamcore.conformance import assert_conforms, make_cases, run_suite
from slamcore.reference import estimate
from slamcore.reference.backend import NumpyBackend


class BrokenFB3(NumpyBackend):
    """FB3 whose updated landmark covariances come out 10% too small (an overconfident update)."""

    name = "broken"

    def compute(self, block, inputs):
        if block != "FB3":
            return super().compute(block, inputs)
        out = estimate.run(self.spec, self.state, inputs)
        m, k = np.nonzero(self.state["assoc"] >= 0)
        slot = self.state["assoc"][m, k]
        self.state["lm_cov"][m, slot] *= 0.9
        return out


def test_reference_conforms_to_itself():
    results = run_suite("numpy")
    assert [r.block for r in results] == ["FB1", "association", "FB2", "FB3", "FB4", "FB5"]
    assert all(r.passed and r.max_rel_err == 0 for r in results)


def test_a_broken_backend_fails_naming_the_block():
    results = {r.block: r for r in run_suite(BrokenFB3)}
    assert not results["FB3"].passed and results["FB3"].max_rel_err > 1e-3
    assert any("lm_cov" in f for f in results["FB3"].failures)
    assert all(r.passed for b, r in results.items() if b != "FB3")
    with pytest.raises(AssertionError, match="FB3"):
        assert_conforms(BrokenFB3)


def test_conformance_cli_exit_codes(cli):
    r = cli("conformance", "numpy")
    assert r.returncode == 0 and "FB5" in r.stdout and "FAIL" not in r.stdout
    r = cli("conformance", "nosuch")
    assert r.returncode == 2 and "unknown backend 'nosuch'" in r.stderr


def test_a_failed_conformance_is_the_table_and_one_error_line(cli):
    """float32 cannot meet a relative tolerance of 1e-12: every block fails, the table says where, and stderr holds
    one line saying so (exit 1)."""
    r = cli("conformance", "opengl", "--rtol", "1e-12")
    lines = r.stderr.strip().splitlines()
    assert r.returncode == 1 and "FAIL" in r.stdout and len(lines) == 1 and "Traceback" not in r.stderr
    assert lines[0].startswith("slamcore: error: backend 'opengl' differs from the reference in FB1")


def test_conformance_takes_backend_options(cli):
    r = cli("conformance", "cpu_mp", "--option", "workers=3")
    assert r.returncode == 0 and "'cpu_mp', workers=3" in r.stdout and "FAIL" not in r.stdout, r.stdout + r.stderr
    r = cli("conformance", "cpu_mp", "--option", "workrs=3")
    assert r.returncode == 2 and "Traceback" not in r.stderr
    assert r.stderr.strip() == ("slamcore: error: config: unknown key 'backends.options.cpu_mp.workrs' "
                                "(allowed here: workers, force_workers, stall_s)")


class RefusesAll(NumpyBackend):
    """A backend with no code for any block of any model."""

    name = "refuses_all"

    def refuses(self, block, spec):
        return "no kernels"


def test_a_backend_that_refuses_every_case_does_not_pass():
    results = run_suite(RefusesAll, cases=make_cases(0, particles=16))
    assert results and all(not r.passed and r.cases == 0 and r.refused for r in results)
