"""A plugin can add a subcommand (issue 28, item 7): a third party's `slamcore.commands.Command`, registered through
`register_commands` like the built-in ones, is in `slamcore --help` and runs with its own exit code; a name a
built-in holds is refused with one warning line; what a command plugin raises is one line naming it, exit 1."""

import json
import os

import pytest

#: `slamcore --help`'s commands before they became plugins (`slamcore/cli.py` of 9fe7359), in that order, and
#: `smooth` (issue 30) after them.
BUILTIN = ["run", "replay", "sweep", "info", "import", "export", "recover", "plot", "plugins", "eval", "conformance",
           "bench", "smooth"]
DIST = "slamcore-command-test"

HELLO = '''import sys

from slamcore import ConfigError, hookimpl
from slamcore.commands import Command, print_json


class Hello(Command):
    name = "hello"
    help = "greet someone (a test plugin's command)"

    def add_arguments(self, parser):
        parser.add_argument("who", help="whom to greet")
        parser.add_argument("--code", type=int, default=0, help="the exit code to end with")
        parser.add_argument("--json", action="store_true", help="the greeting as JSON")

    def run(self, args):
        if args.json:
            print_json({"hello": args.who})
        else:
            print(f"hello, {args.who}")
        return args.code


class Boom(Command):
    name = "boom"
    help = "fail in one of several ways"

    def add_arguments(self, parser):
        parser.add_argument("how", choices=["raise", "exit", "none", "config"], help="how to fail")

    def run(self, args):
        print("before the failure")
        if args.how == "raise":
            raise RuntimeError("made\\nfor the test")
        if args.how == "exit":
            sys.exit(4)
        if args.how == "config":
            raise ConfigError("boom: a setting of its own is wrong")
        return None


class Broken(Command):
    name = "broken"
    help = "a command whose arguments fail"

    def add_arguments(self, parser):
        parser.add_argument("needed", help="declared before the failure")
        raise ValueError("no arguments today")


@hookimpl
def register_commands(register):
    for cls in (Hello, Boom, Broken):
        register(cls)
'''

# takes the built-in's `run` (and a name of its own, refused with it: a clash refuses the whole plugin)
CLASH = '''from slamcore import hookimpl
from slamcore.commands import Command


class Run(Command):
    name = "run"
    help = "a third party's run"

    def run(self, args):
        print("the third party's run")
        return 0


class Hola(Command):
    name = "hola"
    help = "greet in Spanish"

    def run(self, args):
        print("hola")
        return 0


@hookimpl
def register_commands(register):
    register(Run)
    register(Hola)
'''


@pytest.fixture(scope="module")
def plugin_env(tmp_path_factory):
    """A distribution of two command plugins on PYTHONPATH (its dist-info makes them entry points)."""
    site = tmp_path_factory.mktemp("site")
    (site / "slamcore_command_hello.py").write_text(HELLO)
    (site / "slamcore_command_clash.py").write_text(CLASH)
    info = site / "slamcore_command_test-0.1.dist-info"
    info.mkdir()
    (info / "METADATA").write_text(f"Metadata-Version: 2.1\nName: {DIST}\nVersion: 0.1\n")
    (info / "entry_points.txt").write_text("[slamcore]\nhello = slamcore_command_hello\n"
                                           "clash = slamcore_command_clash\n")
    return {"PYTHONPATH": f"{site}{os.pathsep}{os.environ.get('PYTHONPATH', '')}"}


def listed_commands(help_text: str) -> list[str]:
    """The command names of `slamcore --help`, in its order."""
    lines = help_text.split("positional arguments:")[1].split("options:")[0].splitlines()[2:]
    return [ln.split()[0] for ln in lines if ln.startswith("    ") and not ln.startswith("      ")]


def warnings(stderr: str) -> list[str]:
    return [ln for ln in stderr.splitlines() if ln.startswith("slamcore: warning: ")]


def one_line(r) -> str:
    """The one line of stderr of a failed command, and no traceback."""
    assert "Traceback" not in r.stderr, r.stderr
    lines = [ln for ln in r.stderr.splitlines() if not ln.startswith("slamcore: warning: ")]
    assert len(lines) == 1 and lines[0].startswith(("slamcore: error: ", "slamcore hello: error: ")), r.stderr
    return lines[0]


def test_the_builtin_commands_are_a_plugin_in_their_order(cli):
    r = cli("--help")
    assert r.returncode == 0 and listed_commands(r.stdout) == BUILTIN
    mine = next(p for p in json.loads(cli("plugins", "--json").stdout) if p["plugin"] == "commands")
    assert mine["builtin"] and mine["module"] == "slamcore.commands.builtin" and mine["commands"] == BUILTIN
    assert "\n  command conformance\n" in cli("plugins").stdout


def test_a_plugin_adds_a_command_that_runs_with_its_exit_code(cli, plugin_env):
    r = cli("--help", env=plugin_env)
    assert r.returncode == 0 and listed_commands(r.stdout) == [*BUILTIN, "hello", "boom", "broken"]
    assert "greet someone (a test plugin's command)" in r.stdout
    r = cli("hello", "--help", env=plugin_env)
    assert r.returncode == 0 and r.stdout.startswith("usage: slamcore hello [-h] [--debug] [--version]")
    r = cli("hello", "world", env=plugin_env)
    assert (r.returncode, r.stdout) == (0, "hello, world\n")
    r = cli("hello", "world", "--code", "3", env=plugin_env)
    assert (r.returncode, r.stdout) == (3, "hello, world\n")
    r = cli("hello", "world", "--json", env=plugin_env)  # stdout is the command's own: no plugin redirect
    assert r.returncode == 0 and json.loads(r.stdout) == {"hello": "world"}
    r = cli("hello", env=plugin_env)  # argparse's usage error, as for a built-in command
    assert r.returncode == 2 and one_line(r) == \
        "slamcore hello: error: the following arguments are required: who (see slamcore hello --help)"
    listed = {p["plugin"]: p for p in json.loads(cli("plugins", "--json", env=plugin_env).stdout)}
    assert listed["hello"]["distribution"] == DIST and listed["hello"]["commands"] == ["hello", "boom", "broken"]
    assert "hello (slamcore_command_hello, slamcore-command-test): loaded\n  command hello\n" in \
        cli("plugins", env=plugin_env).stdout


def test_a_name_a_builtin_holds_is_refused_with_one_warning_and_run_still_works(cli, plugin_env):
    r = cli("run", "configs/sim.yaml", "--set", "steps=3", env=plugin_env)
    assert r.returncode == 0 and r.stdout.startswith("FastSLAM 2.0: 3 steps"), r.stderr
    assert warnings(r.stderr) == [
        f"slamcore: warning: plugin 'clash' of {DIST} not loaded: command 'run' is already registered by plugin "
        "'commands' of slamcore (built-in); rename it, or leave that plugin out with "
        "SLAMCORE_PLUGINS=-slamcore:commands"]
    assert "hola" not in listed_commands(cli("--help", env=plugin_env).stdout)  # refused with its plugin
    clash = next(p for p in json.loads(cli("plugins", "--json", env=plugin_env).stdout) if p["plugin"] == "clash")
    assert not clash["loaded"] and clash["commands"] == []


def test_leaving_the_builtin_commands_out_lets_a_third_party_take_run(cli, plugin_env):
    env = {**plugin_env, "SLAMCORE_PLUGINS": "-slamcore:commands"}
    r = cli("--help", env=env)
    assert listed_commands(r.stdout) == ["run", "hola", "hello", "boom", "broken"]  # by entry-point name
    r = cli("run", env=env)
    assert (r.returncode, r.stdout, warnings(r.stderr)) == (0, "the third party's run\n", [])


def test_an_allowlist_keeps_the_builtin_commands(cli, plugin_env):
    r = cli("--help", env={**plugin_env, "SLAMCORE_PLUGINS": "numpy,sim"})
    assert listed_commands(r.stdout) == BUILTIN  # the test plugins are left out, the command line is not
    r = cli("plugins", env={**plugin_env, "SLAMCORE_PLUGINS": "numpy,sim"})
    assert r.returncode == 0 and "commands (slamcore.commands.builtin, built-in): loaded" in r.stdout
    assert f"hello (slamcore_command_hello, {DIST}): not loaded: left out by SLAMCORE_PLUGINS" in r.stdout


WHO = f"command 'boom' (class slamcore_command_hello.Boom, plugin 'hello' of {DIST})"
LEAVE_OUT = f"fix the plugin or leave it out (SLAMCORE_PLUGINS=-{DIST}:hello)"


@pytest.mark.parametrize(("how", "code", "line"), [
    ("raise", 1, f"{WHO} failed in run: RuntimeError: made for the test; {LEAVE_OUT}; --debug shows the traceback"),
    ("exit", 1, f"{WHO} failed in run: called sys.exit(4); a plugin must not exit the process; {LEAVE_OUT}"),
    ("none", 1, f"{WHO} returned None (NoneType) from run, not an exit code (an int 0 to 255: "
                f"slamcore.errors.EXIT_OK, ...); {LEAVE_OUT}"),
    ("config", 2, "boom: a setting of its own is wrong"),  # slamcore's own error: its line and its code
])
def test_a_command_that_fails_is_one_line_naming_the_plugin(cli, plugin_env, how, code, line):
    r = cli("boom", how, env=plugin_env)
    assert (r.returncode, one_line(r)) == (code, f"slamcore: error: {line}")
    assert r.stdout == "before the failure\n"  # what it printed stays on stdout


def test_debug_shows_a_failed_commands_traceback_with_the_same_exit_code(cli, plugin_env):
    r = cli("--debug", "boom", "raise", env=plugin_env)
    assert r.returncode == 1 and "Traceback" in r.stderr and 'raise RuntimeError("made' in r.stderr
    assert r.stderr.splitlines()[-1].startswith(f"slamcore: error: {WHO} failed in run: RuntimeError")


def test_a_command_whose_arguments_fail_fails_alone(cli, plugin_env):
    r = cli("broken", "anything", "--at-all", env=plugin_env)
    assert r.returncode == 1 and one_line(r) == (
        f"slamcore: error: command 'broken' (class slamcore_command_hello.Broken, plugin 'hello' of {DIST}) failed in "
        f"add_arguments: ValueError: no arguments today; fix the plugin or leave it out "
        f"(SLAMCORE_PLUGINS=-{DIST}:hello); --debug shows the traceback")
    r = cli("hello", "again", env=plugin_env)  # the plugin's other commands, and every built-in, still work
    assert (r.returncode, r.stdout) == (0, "hello, again\n")
    assert cli("eval", "--help", env=plugin_env).returncode == 0


def test_a_command_class_without_a_word_for_a_name_is_refused_at_import():
    from slamcore.commands import Command

    for bad in ("", "two words", "-x", None):
        with pytest.raises(TypeError, match="is not a word"):
            type("Bad", (Command,), {"name": bad, "help": "h"})
    with pytest.raises(TypeError, match="is not a line of text"):
        type("Bad", (Command,), {"name": "ok"})


def test_the_example_in_architecture_md_is_a_working_command_plugin(cli, tmp_path):
    """docs/architecture.md's example of a command plugin, as printed there, installed and run."""
    import textwrap

    from conftest import ROOT

    page = (ROOT / "docs" / "architecture.md").read_text()
    example = page.split("- **Commands**")[1].split("```python\n")[1].split("```")[0]
    (tmp_path / "slamcore_doc_hello.py").write_text(textwrap.dedent(example))
    info = tmp_path / "slamcore_doc_hello-0.1.dist-info"
    info.mkdir()
    (info / "METADATA").write_text("Metadata-Version: 2.1\nName: slamcore-doc-hello\nVersion: 0.1\n")
    (info / "entry_points.txt").write_text("[slamcore]\ndoc_hello = slamcore_doc_hello\n")
    env = {"PYTHONPATH": f"{tmp_path}{os.pathsep}{os.environ.get('PYTHONPATH', '')}"}
    assert "hello" in listed_commands(cli("--help", env=env).stdout)
    r = cli("hello", "world", env=env)
    assert (r.returncode, r.stdout, r.stderr) == (0, "hello, world\n", "")


def test_a_plugin_commands_closed_stdout_is_quiet_as_a_builtins(plugin_env):
    """`slamcore hello world | head -c0`: the reader gone before the command prints is no failure of the plugin's
    (exit 0, nothing on stderr), as for every built-in command."""
    import subprocess
    import sys

    from conftest import ROOT

    r, w = os.pipe()
    os.close(r)
    try:
        done = subprocess.run([sys.executable, "-m", "slamcore.cli", "hello", "world"], stdout=w,
                              stderr=subprocess.PIPE, cwd=ROOT, timeout=120,
                              env={**os.environ, **plugin_env, "SLAMCORE_PLUGINS": f"-{DIST}:clash"})
    finally:
        os.close(w)
    assert (done.returncode, done.stderr.decode()) == (0, "")
