"""Bad input: one line naming the problem, exit code 2 (configuration) or 1 (data), no traceback."""

import pytest

CASES = [
    ("malformed.yaml", "filter: [particles: 3\n", "malformed YAML at line"),
    ("unknown_key.yaml", "filter:\n  partcles: 10\n", "unknown key 'filter.partcles'"),
    ("wrong_type.yaml", "filter:\n  particles: many\n", "filter.particles"),
    ("unknown_backend.yaml", "backends:\n  FB3: cuda\n", "backends.FB3: unknown backend 'cuda'"),
    ("unknown_block.yaml", "backends:\n  FB9: numpy\n", "unknown key 'backends.FB9'"),
    ("unknown_scheme.yaml", "filter:\n  resampling:\n    scheme: magic\n", "'systematic'"),
    ("unknown_source.yaml", "source:\n  kind: nowhere\n", "unknown source 'nowhere'"),
    ("bad_source_option.yaml", "source:\n  stpes: 3\n", "unknown key 'source.stpes'"),
    ("not_a_mapping.yaml", "- 1\n- 2\n", "top level must be a mapping"),
    # what `slamcore info BAG --config-only > my.yaml` leaves when info fails: never the simulator in its place
    ("empty.yaml", "", "the config holds no keys"),
    ("only_a_comment.yaml", "# slamcore info failed\n", "the config holds no keys"),
    ("options_of_no_backend.yaml", "backends:\n  options:\n    opencll: {work_group: 32}\n",
     "backends.options.opencll: unknown backend 'opencll'"),
    ("unknown_backend_option.yaml", "backends:\n  options:\n    opencl: {work_grop: 32}\n",
     "unknown key 'backends.options.opencl.work_grop' (allowed here: platform, device, work_group, fuse, "
     "fb5_one_group, gather_rows)"),
    ("bad_backend_option.yaml", "backends:\n  options:\n    opencl: {fuse: maybe}\n",
     "backends.options.opencl.fuse: Input should be a valid boolean"),
    ("options_for_no_options.yaml", "backends:\n  options:\n    numpy: {threads: 2}\n",
     "unknown key 'backends.options.numpy.threads' (allowed here: none)"),
]


@pytest.mark.parametrize("name,text,message", CASES, ids=[c[0] for c in CASES])
def test_bad_config_gives_one_line_and_exit_2(cli, tmp_path, name, text, message):
    p = tmp_path / name
    p.write_text(text)
    r = cli("run", str(p), "--out", str(tmp_path / "out"))
    assert r.returncode == 2
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and message in lines[0], r.stderr
    assert "Traceback" not in r.stderr


def test_bad_override_and_missing_file(cli, tmp_path):
    r = cli("run", "configs/sim.yaml", "--set", "filter.particles=-3")
    assert r.returncode == 2 and "filter.particles" in r.stderr and "Traceback" not in r.stderr
    r = cli("run", str(tmp_path / "nope.yaml"))
    assert r.returncode == 2 and "cannot read" in r.stderr


@pytest.mark.parametrize("where", ["before", "after"])
def test_debug_shows_the_traceback_anywhere_and_keeps_the_exit_code(cli, tmp_path, where):
    p = tmp_path / "u.yaml"
    p.write_text("filter:\n  partcles: 10\n")
    r = cli("--debug", "run", str(p)) if where == "before" else cli("run", str(p), "--debug")
    assert r.returncode == 2 and "Traceback" in r.stderr and "filter.partcles" in r.stderr.splitlines()[-1]


def test_nan_and_out_of_order_data_stop_with_exit_1_and_keep_the_log(tmp_path):
    import json

    import numpy as np

    from slamcore.config import load_config
    from slamcore.errors import RunError
    from slamcore.plugins import Registry, get_registry
    from slamcore.run import run
    from slamcore.sources.sim import SimSource

    class Bad(SimSource):
        kind = "bad"

        def steps(self):
            for k, s in enumerate(super().steps()):
                if k == 20:
                    s.z[0, 0] = np.nan if self.options.seed == 1 else s.z[0, 0]
                    s.t = s.t if self.options.seed == 1 else 0.0
                yield s

    base = get_registry()
    reg = Registry(base.pm)
    reg.backends, reg.sources, reg.sinks = dict(base.backends), {**base.sources, "bad": Bad}, dict(base.sinks)
    for seed, msg in ((1, "NaN or infinite observation"), (2, "before the previous step")):
        cfg = load_config(None, ["source.kind=bad", f"source.seed={seed}", "source.steps=40",
                                 "output.sinks.plot=false"])
        out = tmp_path / f"s{seed}"
        with pytest.raises(RunError, match=msg) as exc:
            run(cfg, out, progress=False, registry=reg)
        assert "step 20" in str(exc.value)
        assert len((out / "trajectory.tum").read_text().splitlines()) == 20  # what was estimated is kept
        assert msg in json.loads((out / "summary.json").read_text())["error"]


def test_configuration_reference_is_up_to_date():
    from conftest import ROOT
    from slamcore.config import reference_markdown

    doc = (ROOT / "docs" / "configuration.md").read_text()
    assert doc == reference_markdown(), "regenerate: python -m slamcore.config > docs/configuration.md"
    for key in ("seed", "filter.particles", "filter.resampling.scheme", "filter.resampling.threshold",
                "backends.default", "backends.FB1", "backends.FB5", "backends.association", "source.kind",
                "source.path"):
        assert f"`{key}`" in doc, key


def test_every_shipped_config_validates():
    from conftest import ROOT
    from slamcore.config import load_config

    configs = sorted((ROOT / "configs").glob("*.yaml"))
    assert len(configs) >= 4
    for path in configs:
        load_config(path)


def test_a_failing_sink_stops_the_run_with_one_line_and_the_others_finish(tmp_path, cli):
    """A third-party sink that raises is the run's failure, named in one line (exit 1); the built-in sinks still
    finish: the trajectory so far, summary.json with the error, and a complete MCAP."""
    import json
    import textwrap

    from slamcore.record.reader import read_log

    plugin = tmp_path / "boom_sink.py"
    plugin.write_text(textwrap.dedent('''
        from slamcore import hookimpl
        from slamcore.sinks import Sink

        class Boom(Sink):
            name = "boom"

            def on_step(self, record):
                if record.inputs.step == 5:
                    raise ZeroDivisionError("division by zero")

        @hookimpl
        def register_sinks(register):
            register(Boom)
    '''))
    code = textwrap.dedent(f'''
        import sys
        import boom_sink
        from slamcore import plugins
        reg = plugins.get_registry()
        plugins.register_module(reg, boom_sink, "boom")
        from slamcore.cli import main
        sys.exit(main(["run", "configs/sim.yaml", "--out", {str(tmp_path / "out")!r}, "--set", "source.steps=20",
                       "--set", "output.sinks.plot=false"]))
    ''')
    import os
    import subprocess
    import sys

    from conftest import ROOT

    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT,
                       env={**os.environ, "PYTHONPATH": str(tmp_path)}, timeout=600)
    assert r.returncode == 1, r.stderr
    assert r.stderr.strip().splitlines() == [
        "slamcore: error: sink 'boom' (class boom_sink.Boom, plugin 'boom') failed in on_step: ZeroDivisionError: "
        "division by zero; fix the plugin or leave it out (SLAMCORE_PLUGINS=-boom); --debug shows the traceback "
        f"(the 6 steps before it are in {tmp_path / 'out'})"]  # the plugin and the hook (issue 27 rule 2)
    out = tmp_path / "out"
    assert len((out / "trajectory.tum").read_text().splitlines()) == 6
    assert "sink 'boom' (class boom_sink.Boom" in json.loads((out / "summary.json").read_text())["error"]
    assert len(list(read_log(out / "run.mcap").steps())) == 6
