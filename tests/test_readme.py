"""Every code block of the documents (DOCS) that a user would run, run or parsed here.

The blocks are read from the Markdown when the tests are collected, so a snippet that breaks fails
the suite. A fence's tag says what a block is:

- ``python``: executed in a subprocess, in a temporary folder. Before it runs, the test replaces
  ``total_steps=N`` with ``total_steps=TINY_STEPS`` (a snippet that trains trains for seconds),
  the string ``"RUN_DIR"`` with a run folder the README's own training snippet wrote, and
  ``"OUT_DIR"`` with that run exported by the README's own ``python -m derl_rnn.export`` command.
- ``sh``: each command is checked without training. ``python -m derl_rnn.X ARGS``: the module must
  exist and its argument parser must accept ARGS (``derl_rnn.run``'s whole config check included);
  ``python experiments/X.py ARGS``: the same for the script; ``pip install`` names only extras that
  setup.py has; ``python -m pytest`` names only test files that exist. A command no rule knows fails.
- ``text``: output, layouts and synopses; never run.

A command or snippet that names an extra (``minigrid``, ``popgym``, ``onnx``, ``derl_rnn.tune``, ``--backend
ray``, ...) skips without that extra, naming it (``tests.helpers.requires_extra``); with every extra installed
(.ci/run's second stage) each one is checked. Every link between the documents must land on a file and a
heading, and every script in experiments/ must have its entry in the experiments' guides.

The blocks that train are marked ``slow``; the quick loop (``-m "not slow"``) parses every command.
"""

from __future__ import annotations

import argparse
import ast
import importlib
import importlib.util
import os
import re
import runpy
import shlex
import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
DOCS = ("README.md", "experiments/README.md", "experiments/benchmarks/README.md", "experiments/DECISIONS.md")
GUIDES = ("experiments/README.md", "experiments/benchmarks/README.md")  # how to run every script in experiments/
LONGEST = {"README.md": 200, "experiments/README.md": 250}  # lines: a guide, not a lab notebook
WIDEST = 200  # characters in a line of any of DOCS
# the setup.py extras a command or snippet needs when it names one, and the module each installs
EXTRA_MODULES = {
    "minigrid": "minigrid",
    "popgym": "popgym",
    "onnx": "tf2onnx",
    "ray": "ray",
    "tune": "optuna",
    "stats": "rliable",
    "envpool": "envpool",
    "compare": "ncps",
}
TAGS = ("python", "sh", "text")
TINY_STEPS = 256  # a multiple of every --num-envs a snippet may use
PLACEHOLDERS = ("RUN_DIR", "OUT_DIR")
NOT_CHECKED = {  # commands outside this package: named, so that an unknown one fails
    "ray": "needs a cluster (experiments/README.md's Ray section; tests/test_ray.py runs one)",
    "tensorboard": "a viewer",
}


@dataclass(frozen=True)
class Block:
    doc: str
    line: int  # of the opening fence
    tag: str
    code: str

    @property
    def where(self) -> str:
        return f"{self.doc}:{self.line}"


def read_blocks(doc: str) -> list[Block]:
    blocks, lines = [], (ROOT / doc).read_text().splitlines()
    fence = re.compile(r"^```\s*(\S*)\s*$")
    i = 0
    while i < len(lines):
        m = fence.match(lines[i])
        if not m:
            i += 1
            continue
        start, tag, body = i + 1, m.group(1), []
        i += 1
        while i < len(lines) and not lines[i].startswith("```"):
            body.append(lines[i])
            i += 1
        if i == len(lines):
            raise AssertionError(f"{doc}:{start}: a code block that never closes")
        blocks.append(Block(doc, start, tag, "\n".join(body) + "\n"))
        i += 1
    return blocks


BLOCKS = [b for doc in DOCS for b in read_blocks(doc)]
PYTHON = [b for b in BLOCKS if b.tag == "python"]
SHELL = [b for b in BLOCKS if b.tag == "sh"]
TRAINS = [b for b in PYTHON if "derl_rnn.train(" in b.code]


def commands(block: Block) -> list[tuple[int, list[str]]]:
    """(line, argv) of every command in a shell block: continuations joined, comments dropped,
    ``&&`` chains split, ``VAR=value`` and ``taskset -c N`` prefixes left out."""
    out, text, first = [], "", None
    for n, raw in enumerate(block.code.splitlines(), block.line + 1):
        first = n if first is None else first
        text += raw[:-1] + " " if raw.endswith("\\") else raw
        if raw.endswith("\\"):
            continue
        words = shlex.split(text, comments=True)
        text, line, first = "", first, None
        while words:
            cut = words.index("&&") if "&&" in words else len(words)
            argv, words = words[:cut], words[cut + 1 :]
            while argv and re.match(r"^[A-Z_][A-Z0-9_]*=", argv[0]):
                argv = argv[1:]
            if argv[:2] == ["taskset", "-c"]:
                argv = argv[3:]
            if argv:
                out.append((line, argv))
    return out


COMMANDS = [(f"{b.where}+{line - b.line}", argv) for b in SHELL for line, argv in commands(b)]


def test_every_block_says_what_it_is():
    untagged = [f"{b.where} ({b.tag or 'no tag'})" for b in BLOCKS if b.tag not in TAGS]
    assert not untagged, f"tag each fence with one of {TAGS}: {untagged}"
    assert TRAINS, "README.md should train from Python (derl_rnn.train); the snippets that use RUN_DIR need it"


def test_the_two_commands_come_first():
    first = read_blocks("README.md")[0].code.splitlines()
    assert first == [
        "pip install -e . && python -m derl_rnn.run --alg ppo --policy ltc",
        'pip install -e ".[test]" && python -m pytest',
    ]


def anchor(heading: str) -> str:
    """GitHub's anchor of a Markdown heading."""
    return re.sub(r"[^\w\- ]", "", heading.strip().lower()).replace(" ", "-")


def test_docs_stay_guides():
    for doc in DOCS:
        lines = (ROOT / doc).read_text().splitlines()
        assert len(lines) <= LONGEST.get(doc, len(lines)), f"{doc}: {len(lines)} lines, more than {LONGEST[doc]}"
        wide = [n for n, line in enumerate(lines, 1) if len(line) > WIDEST]
        assert not wide, f"{doc}: lines {wide} are wider than {WIDEST} characters"


def test_every_experiment_script_is_in_the_guides():
    text = "".join((ROOT / doc).read_text() for doc in GUIDES)
    scripts = sorted(
        p.name for folder in ("experiments", "experiments/benchmarks") for p in (ROOT / folder).glob("*.py")
    )
    missing = [name for name in scripts if f"{name}`" not in text and f"/{name}" not in text]
    assert not missing, f"{missing}: say in {' or '.join(GUIDES)} what each answers, its command and where it writes"


def test_links_between_the_docs_land():
    for doc in DOCS:
        text = (ROOT / doc).read_text()
        for target, fragment in re.findall(r"\]\(([^)#\s]*)(?:#([^)\s]*))?\)", text):
            if target.startswith(("http://", "https://")):
                continue
            path = (ROOT / doc).parent / target if target else ROOT / doc
            assert path.exists(), f"{doc} links to {target}, which does not exist"
            if fragment:
                headings = {anchor(h) for h in re.findall(r"^#+ (.*)$", path.read_text(), re.M)}
                assert fragment in headings, f"{doc} links to {target}#{fragment}: no such heading"


# --- shell commands: parsed, not trained ------------------------------------------------------


class Parsed(Exception):
    """Raised by the outermost parse_args of a command, after parsing: the command stops there."""


STOP = [True]  # whether parse_args raises Parsed (off while derl_rnn.run's own check runs)


@pytest.fixture
def parse_only(monkeypatch):
    """Make the outermost ``parse_args`` call of whatever runs next raise ``Parsed`` once it parsed
    (derl_rnn's ``cli.Parser`` checks included), so that a script's ``main`` stops before any work."""
    from derl_rnn.cli import Parser

    depth = [0]
    STOP[0] = True

    def wrap(original):
        def parse_args(self, args=None, namespace=None):
            depth[0] += 1
            try:
                parsed = original(self, args, namespace)
            finally:
                depth[0] -= 1
            if depth[0] == 0 and STOP[0]:
                raise Parsed(parsed)
            return parsed

        return parse_args

    monkeypatch.setattr(argparse.ArgumentParser, "parse_args", wrap(argparse.ArgumentParser.parse_args))
    monkeypatch.setattr(Parser, "parse_args", wrap(Parser.parse_args))
    monkeypatch.chdir(ROOT)


def accepts(call, argv: list[str], capsys) -> None:
    """``call()`` parses ``argv``: a parse error fails with the parser's own line; --help passes."""
    try:
        call()
    except Parsed:
        pass
    except SystemExit as e:
        if e.code not in (0, None):
            pytest.fail(f"{shlex.join(argv)}: exit {e.code}: {capsys.readouterr().err.strip()}")
    else:
        if "--help" not in argv and "-h" not in argv:
            raise AssertionError(f"{shlex.join(argv)}: ran without parsing its arguments")


def python_m(module: str, args: list[str], capsys, monkeypatch) -> None:
    assert module.startswith("derl_rnn.") or module == "derl_rnn", f"python -m {module}: not this package"
    assert importlib.util.find_spec(module) is not None, f"python -m {module}: no such module"
    if module == "derl_rnn.run" and "--resume" in args and set(args) & set(PLACEHOLDERS):
        from derl_rnn.cli import build_parser
        from derl_rnn.config import PPOConfig

        given = {a[2:].replace("-", "_") for a in args if a.startswith("--")} - {"resume"}
        assert given <= set(PPOConfig.RESUME_MAY_CHANGE), f"{shlex.join(args)}: --resume takes only those flags"
        accepts(lambda: build_parser(PPOConfig()).parse_args(args), args, capsys)
        return
    if module == "derl_rnn.run":  # the whole check a run makes before it writes anything
        from derl_rnn.cli import parse_config

        def check():
            STOP[0] = False  # parse_config parses three times, and checks the config after the last
            try:
                parse_config(args, "python -m derl_rnn.run")
            finally:
                STOP[0] = True
            raise Parsed()

        accepts(check, args, capsys)
        return
    main = importlib.import_module(module).main
    own, fixed = (args[: args.index("--")], args[args.index("--") + 1 :]) if "--" in args else (args, [])
    accepts(lambda: main(own), own, capsys)
    if module == "derl_rnn.tune":
        python_m("derl_rnn.run", fixed, capsys, monkeypatch)  # the fixed settings after --


def setup_extras() -> set[str]:
    tree = ast.parse((ROOT / "setup.py").read_text())
    for node in ast.walk(tree):
        if isinstance(node, ast.keyword) and node.arg == "extras_require" and isinstance(node.value, ast.Dict):
            return {k.value for k in node.value.keys if isinstance(k, ast.Constant)}
    raise AssertionError("setup.py has no extras_require dict")


def extras_named(text: str) -> list[str]:
    """The extras of EXTRA_MODULES that ``text`` names as a word: ``minigrid:...``, ``--preset popgym``,
    ``derl_rnn.tune``, ``--onnx``, ``--backend ray``."""
    return [extra for extra in EXTRA_MODULES if re.search(rf"(?<![A-Za-z]){extra}(?![A-Za-z])", text)]


def require_extras(text: str) -> None:
    """Skip, naming the extra, unless every extra that ``text`` names is installed."""
    from tests.helpers import requires_extra

    for extra in extras_named(text):
        requires_extra(extra, EXTRA_MODULES[extra])


def test_extras_are_named_as_setup_py_has_them():
    assert set(EXTRA_MODULES) <= setup_extras()
    assert extras_named("python -m derl_rnn.run --preset minigrid-memory --policy gru") == ["minigrid"]
    assert extras_named("python -m derl_rnn.export RUN_DIR OUT_DIR --onnx") == ["onnx"]
    assert extras_named("python experiments/every_cell.py --backend ray --address auto") == ["ray"]
    assert extras_named("python -m derl_rnn.tune --space s.json -- --policy gru") == ["tune"]
    assert extras_named("python -m derl_rnn.run --policy gru --total-steps 100000") == []


def check_command(argv: list[str], capsys, monkeypatch) -> None:
    name, args = argv[0], argv[1:]
    if name == "python":  # pip's own line names the extras it installs, and needs none of them
        require_extras(shlex.join(args))
    if name == "pip":
        assert args[:2] == ["install", "-e"], f"{shlex.join(argv)}: only pip install -e is documented"
        for extra in re.findall(r"\[([^\]]*)\]", " ".join(args[2:])):
            unknown = set(extra.split(",")) - setup_extras()
            assert not unknown, f"{shlex.join(argv)}: setup.py has no extra {sorted(unknown)}"
    elif name == "python" and args[:2] == ["-m", "pytest"]:
        for path in (a.split("::")[0] for a in args[2:] if a.startswith("tests")):
            assert (ROOT / path).exists(), f"{shlex.join(argv)}: no {path}"
    elif name == "python" and args[:1] == ["-m"]:
        python_m(args[1], args[2:], capsys, monkeypatch)
    elif name == "python" and args and args[0].endswith(".py"):
        script = ROOT / args[0]
        assert script.exists(), f"{shlex.join(argv)}: no {args[0]}"
        monkeypatch.setattr(sys, "argv", [str(script), *args[1:]])
        monkeypatch.syspath_prepend(str(script.parent))  # as `python X.py` does: its folder's modules import
        accepts(lambda: runpy.run_path(str(script), run_name="__main__"), args, capsys)
    elif name == "bash":
        assert (ROOT / args[0]).exists(), f"{shlex.join(argv)}: no {args[0]}"
    else:
        assert name in NOT_CHECKED, f"{shlex.join(argv)}: a command this test does not know; add a rule for it"


@pytest.mark.parametrize("argv", [a for _, a in COMMANDS], ids=[w for w, _ in COMMANDS])
def test_shell_command_parses(argv, parse_only, capsys, monkeypatch):
    check_command(argv, capsys, monkeypatch)


def test_a_missing_module_fails_loudly(parse_only, capsys, monkeypatch):
    with pytest.raises(AssertionError, match="no such module"):
        check_command(["python", "-m", "derl_rnn.no_such_module", "--help"], capsys, monkeypatch)
    with pytest.raises(pytest.fail.Exception, match="exit 2"):
        check_command(["python", "-m", "derl_rnn.run", "--policy", "no_such_cell"], capsys, monkeypatch)


# --- Python snippets: executed ------------------------------------------------------------------


def run_python(code: str, cwd: Path, where: str) -> str:
    """Run ``code`` in a fresh interpreter in ``cwd``; its stdout, or a failure with its output."""
    done = subprocess.run(
        [sys.executable, "-c", code],
        cwd=cwd,
        env={**os.environ, "PYTHONPATH": os.pathsep.join([str(ROOT), os.environ.get("PYTHONPATH", "")])},
        capture_output=True,
        text=True,
        timeout=600,
    )
    if done.returncode:
        pytest.fail(f"{where} failed (exit {done.returncode}):\n{done.stdout[-3000:]}\n{done.stderr[-3000:]}")
    return done.stdout


def tiny(code: str) -> str:
    return re.sub(r"total_steps=[0-9_]+", f"total_steps={TINY_STEPS}", code)


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory) -> Path:
    """The run folder README.md's training snippet writes, at TINY_STEPS."""
    cwd = tmp_path_factory.mktemp("train")
    run_python(tiny(TRAINS[0].code), cwd, TRAINS[0].where)
    found = sorted(p.parent for p in cwd.glob("runs/*/checkpoint.npz"))
    assert len(found) == 1, f"{TRAINS[0].where} should write one run folder under runs/, wrote {found}"
    return found[0]


@pytest.fixture(scope="module")
def out_dir(run_dir, tmp_path_factory) -> Path:
    """``run_dir`` exported by README.md's own ``python -m derl_rnn.export RUN_DIR OUT_DIR``."""
    export = [a for _, a in COMMANDS if a[:3] == ["python", "-m", "derl_rnn.export"] and a[3:] == list(PLACEHOLDERS)]
    assert export, "README.md should show python -m derl_rnn.export RUN_DIR OUT_DIR"
    out = tmp_path_factory.mktemp("export") / "policy"
    argv = [sys.executable, *export[0][1:3], str(run_dir), str(out)]
    done = subprocess.run(argv, cwd=ROOT, capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, f"{shlex.join(export[0])}: {done.stderr[-3000:]}"
    return out


EXPECTED_OUTPUT = {  # what a snippet prints, where it promises output
    "policy.step(": r"episode: \d+ steps, return -?\d",
    "load_policy(": r"\S+ policy, \d+ units, on \S+",
}


@pytest.mark.slow
@pytest.mark.parametrize("block", PYTHON, ids=[b.where for b in PYTHON])
def test_python_snippet_runs(block, request, tmp_path):
    require_extras(block.code)
    code = tiny(block.code)
    if '"RUN_DIR"' in code:
        code = code.replace('"RUN_DIR"', repr(str(request.getfixturevalue("run_dir"))))
    if '"OUT_DIR"' in code:
        code = code.replace('"OUT_DIR"', repr(str(request.getfixturevalue("out_dir"))))
    if block in TRAINS:  # the fixture ran it; it must have written a run
        assert request.getfixturevalue("run_dir").is_dir()
        return
    printed = run_python(code, tmp_path, block.where)
    for marker, pattern in EXPECTED_OUTPUT.items():
        if marker in block.code:
            assert re.search(pattern, printed), f"{block.where} should print /{pattern}/; it printed {printed!r}"
