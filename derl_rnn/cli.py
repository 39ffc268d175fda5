"""Command lines derived from the config dataclasses: one flag per field, its help and default.

Shared by ``derl_rnn.run``, ``derl_rnn.evaluate`` and the experiment scripts, and by the
launcher, which turns a config back into flags. Errors are one line with exit status 2.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
from collections.abc import Callable
from typing import Any

from derl_rnn.cells.registry import policy_kinds
from derl_rnn.config import ALGS, CONFIGS, PRESETS, OdeOptions, TrainConfig, with_preset
from derl_rnn.envs.spec import EnvSpec
from derl_rnn.system.fields import choices_of, flag_name


def str2bool(text: str) -> bool:
    value = {"true": True, "1": True, "yes": True, "false": False, "0": False, "no": False}.get(text.lower())
    if value is None:
        raise argparse.ArgumentTypeError(f"{text!r} is not a boolean (true/false)")
    return value


def _json(text: str, kind: type, example: str) -> Any:
    try:
        value = json.loads(text)
    except json.JSONDecodeError as e:
        raise argparse.ArgumentTypeError(f"{text!r} is not JSON ({e})") from None
    if not isinstance(value, kind):
        raise argparse.ArgumentTypeError(
            f"{text!r} is not a JSON {kind.__name__.replace('dict', 'object')} such as '{example}'"
        )
    return value


def json_object(text: str) -> dict:
    return _json(text, dict, '{"size": 11}')


def json_list(text: str) -> list:
    return _json(text, list, '["module:Class"]')


def positive_int(text: str) -> int:
    if not text.isdigit() or int(text) < 1:
        raise argparse.ArgumentTypeError(f"{text!r} is not a whole number >= 1")
    return int(text)


class HelpFormatter(argparse.ArgumentDefaultsHelpFormatter):
    """Every flag with its default, but for a default of nothing (None, ''), which the help says."""

    def _get_help_string(self, action: argparse.Action) -> str | None:
        if action.default is None or (isinstance(action.default, str) and not action.default):
            return action.help
        return super()._get_help_string(action)


class Parser(argparse.ArgumentParser):
    """One-line errors; ``checks`` are run on the parsed flags, each returning an error or None
    (for what depends on two flags at once). ``doc``, a module's docstring, gives the description:
    its first line, as plain text."""

    def __init__(self, *args, doc: str = "", **kwargs):
        if doc:
            kwargs["description"] = doc.split("\n")[0].replace("``", "")
        super().__init__(*args, **{"formatter_class": HelpFormatter, **kwargs})
        self.checks: list[Callable[[argparse.Namespace], str | None]] = []

    def parse_args(self, args=None, namespace=None) -> argparse.Namespace:  # type: ignore[override]
        parsed = super().parse_args(args, namespace)
        for check in self.checks:
            if message := check(parsed):
                self.error(message)
        return parsed

    def error(self, message: str):
        """One line, exit status 2."""
        self.exit(2, f"{self.prog}: error: {message}\n")


def config_fields(cls: type[TrainConfig]) -> list[tuple[dataclasses.Field, bool]]:
    """Every flag-bearing field, as (field, belongs to OdeOptions), in the order --help shows them."""
    own = [(f, False) for f in dataclasses.fields(cls) if f.name != "ode"]
    return own + [(f, True) for f in dataclasses.fields(OdeOptions)]


_METAVARS = {bool: "BOOL", int: "N", float: "X", str: "TEXT", dict: "JSON", list: "JSON"}
_TYPES = {bool: str2bool, dict: json_object, list: json_list}


def _help(field: dataclasses.Field) -> str:
    text, choices = field.metadata["help"], choices_of(field)
    if choices:
        text += f" {{{', '.join(c for c in choices if c)}}}"
    return text


def add_config_flags(p: argparse.ArgumentParser, defaults: TrainConfig, suppress: bool = False) -> None:
    """One flag per field of ``defaults``'s class, with ``defaults``'s values as the defaults."""
    for field, is_ode in config_fields(type(defaults)):
        default = getattr(defaults.ode if is_ode else defaults, field.name)
        kind = field.metadata["kind"]
        kw: dict[str, Any] = {} if suppress else {"default": default}
        p.add_argument(
            flag_name(field),
            dest=field.name,
            type=_TYPES.get(kind, kind),
            metavar=_METAVARS[kind],
            help=_help(field),
            **kw,
        )


def parse_config(argv: list[str], prog: str = "python -m derl_rnn.run") -> tuple[TrainConfig, set[str], str]:
    """-> (the config, names of the flags given explicitly, the --resume folder or '').
    Bad values: one line, exit status 2."""
    pre = Parser(add_help=False, prog=prog)
    for name in ("--alg", "--policy", "--preset", "--resume"):
        pre.add_argument(name)
    known = pre.parse_known_args(argv)[0]
    if known.resume:
        return _parse_resume(argv, prog, known.resume)
    if known.preset and known.preset not in PRESETS:
        pre.error(f"--preset {known.preset!r} is unknown; choose from {', '.join(PRESETS)}")
    preset = PRESETS.get(known.preset or "", {})
    alg = known.alg or preset.get("alg", "ppo")
    if alg not in ALGS:
        pre.error(f"--alg {alg!r} is unknown; choose from {', '.join(ALGS)}")
    if preset and preset["alg"] != alg:
        pre.error(f"--preset {known.preset!r} is for --alg {preset['alg']}, not {alg}")
    policy = {"policy": known.policy} if known.policy in policy_kinds() else {}  # a bad one fails when parsed
    defaults = with_preset(known.preset, **policy) if preset else CONFIGS[alg](**policy)
    full, bare = build_parser(defaults, prog), build_parser(defaults, prog, suppress=True)
    args = full.parse_args(argv)
    given = set(vars(bare.parse_args(argv)))
    cls = type(defaults)
    values = {f.name: getattr(args, f.name) for f, _ in config_fields(cls)}
    ode_names = {f.name for f in dataclasses.fields(OdeOptions)}
    try:
        ode = OdeOptions(**{k: v for k, v in values.items() if k in ode_names})
        cfg = cls(**{k: v for k, v in values.items() if k not in ode_names}, ode=ode)
        EnvSpec.of(cfg)  # the wrappers imported: a bad one fails here, before anything is written
    except ValueError as e:
        full.error(str(e))
    for field, is_ode in config_fields(cls):
        reason = cfg.unused_settings().get(field.name)
        default = getattr(defaults.ode if is_ode else defaults, field.name)
        if reason and field.name in given and getattr(cfg.ode if is_ode else cfg, field.name) != default:
            full.error(f"{flag_name(field)} has no effect here: {reason}")
    return cfg, given, args.resume


def _parse_resume(argv: list[str], prog: str, run_dir: str) -> tuple[TrainConfig, set[str], str]:
    """``--resume RUN_DIR``: the saved config, with new values of its ``RESUME_MAY_CHANGE`` settings
    if given; any other setting given must equal the saved one (a run cannot change what it is halfway)."""
    from derl_rnn.run_files.run_folder import CONFIG, is_run, is_started, read_config, saved_step

    error = Parser(prog=prog).error
    if not is_started(run_dir):
        error(f"--resume {run_dir!r} is not a run folder (it has no {CONFIG})")
    try:
        saved = read_config(run_dir)
    except ValueError as e:
        error(str(e))
    args = build_parser(saved, prog, suppress=True).parse_args(argv)
    given = set(vars(args))
    if "alg" in given and args.alg != saved.alg:
        error(f"--alg {args.alg} cannot change when resuming; {run_dir!r} is a {saved.alg} run")
    may_change = saved.RESUME_MAY_CHANGE
    changed = [
        field.name
        for field, is_ode in config_fields(type(saved))
        if field.name in given - set(may_change)
        and getattr(args, field.name) != getattr(saved.ode if is_ode else saved, field.name)
    ]
    if changed:
        allowed = ", ".join("--" + name.replace("_", "-") for name in may_change)
        error(f"--{changed[0].replace('_', '-')} cannot change when resuming; only {allowed} can")
    try:
        cfg = dataclasses.replace(saved, **{name: getattr(args, name) for name in may_change if name in given})
        step = saved_step(run_dir) if is_run(run_dir) else 0
    except ValueError as e:
        error(str(e))
    if "envpool" in (saved.vec_backend, cfg.vec_backend) and saved.vec_backend != cfg.vec_backend:
        error(
            f"--vec-env {cfg.vec_env} cannot change when resuming a run that steps with {saved.vec_backend}: "
            "envpool draws other episodes than the other backends"
        )
    if cfg.total_steps < step:
        error(f"--total-steps {cfg.total_steps} is below the step {step} that {run_dir!r} has reached")
    return cfg, given, run_dir


def build_parser(defaults: TrainConfig, prog: str = "python -m derl_rnn.run", suppress: bool = False) -> Parser:
    """The training command line whose defaults are ``defaults`` (those of an --alg, --policy, --preset)."""
    cls = type(defaults)
    p = Parser(
        prog=prog,
        description="Train a policy; every flag is a field of derl_rnn.config."
        f"{cls.__name__} (the defaults shown are those of this --alg, --policy and --preset).",
        argument_default=argparse.SUPPRESS if suppress else None,
    )
    p.add_argument(
        "--alg", choices=ALGS, help="algorithm (default: %(default)s)", **({} if suppress else {"default": cls.alg})
    )
    p.add_argument(
        "--resume",
        metavar="RUN_DIR",
        **({} if suppress else {"default": ""}),
        help="continue RUN_DIR from its last checkpoint; of the other flags only "
        + ", ".join("--" + name.replace("_", "-") for name in cls.RESUME_MAY_CHANGE)
        + " may change",
    )
    add_config_flags(p, defaults, suppress)
    return p


def to_argv(cfg: TrainConfig) -> list[str]:
    """Flags that make ``parse_config`` rebuild ``cfg``: every field that differs from its default
    (but those ``cfg`` never reads, which the command line refuses)."""
    defaults = with_preset(cfg.preset, policy=cfg.policy) if cfg.preset else type(cfg)(policy=cfg.policy)
    argv = ["--alg", cfg.alg, "--policy", cfg.policy] + (["--preset", cfg.preset] if cfg.preset else [])
    skip = {"policy", "preset", *cfg.unused_settings()}  # the command line refuses settings that do nothing
    for field, is_ode in config_fields(type(cfg)):
        ours, theirs = (cfg.ode, defaults.ode) if is_ode else (cfg, defaults)
        value = getattr(ours, field.name)
        if field.name not in skip and value != getattr(theirs, field.name):
            text = json.dumps(value) if isinstance(value, (dict, list)) else str(value)
            argv += [flag_name(field), text.lower() if isinstance(value, bool) else text]
    return argv
