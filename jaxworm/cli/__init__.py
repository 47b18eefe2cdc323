"""The ``jaxworm`` command line: a thin layer over the library (parse, validate, run, write).

Each sub-command lives in its own module of this package, which names its commands with their
one-line help in ``COMMANDS`` and exposes ``register(subparsers)``, which adds their parsers and
sets ``func`` to a handler taking the parsed arguments and returning an exit code. Errors a user can
fix (bad values, unwritable paths, a step too large) are raised as
:class:`~jaxworm.cli._common.UsageError` or ``ValueError`` and printed as one line.

A command line is parsed twice: first against the list of commands alone (what ``jaxworm --help``
shows, with nothing imported but this package's modules), then by the full parser of the one command
it names, whose module imports what that command needs (jax, the studies) when it is registered or
run. So ``jaxworm --help`` answers without starting jax.
"""

from __future__ import annotations

import argparse
import importlib
import sys

#: Modules that register sub-commands, in the order ``--help`` lists them.
COMMAND_MODULES = ["run", "check", "validate", "sweep", "design_cmds", "explore", "uncertainty", "robust"]
DESCRIPTION = ("Simulate, sweep and optimise the screw-clamping piezoelectric inchworm actuator "
               "(Sun et al., Micromachines 2022). Loads in newtons, frequencies in hertz, speeds in mm/s.")


def _configure_xla() -> None:
    """jaxworm's XLA CPU options (:mod:`jaxworm.engine.xla_flags`), before jax starts computing.

    One jax device per process: the batch's lanes are independent, and two cores are used by two
    pinned worker processes (:mod:`jaxworm.parallel.workers`), each stepping on its own core, rather
    than by two devices of one process that share XLA's thread pool (:class:`~jaxworm.parallel.workers.WorkerPool`
    says why).
    """
    from jaxworm.engine import xla_flags

    xla_flags.configure()


def _enable_compile_cache() -> None:
    """The on-disk cache of compiled kernels: later runs load them (~5 s a process) from disk. It looks
    through the folder with jax's own reader, so it runs once the command is known to run (not for
    ``--help``)."""
    from jaxworm.io import compile_cache

    compile_cache.enable()


class _Parser(argparse.ArgumentParser):
    """An argument parser whose errors are one line: ``jaxworm CMD: error: ...`` and exit status 2."""

    def error(self, message):
        self.exit(2, f"{self.prog}: error: {message} (see --help)\n")


def _commands() -> dict[str, str]:
    """Every sub-command's module, in the order ``--help`` lists them."""
    out = {}
    for name in COMMAND_MODULES:
        for command in importlib.import_module(f"jaxworm.cli.{name}").COMMANDS:
            out[command] = name
    return out


def _top_parser() -> tuple[argparse.ArgumentParser, object]:
    parser = _Parser(prog="jaxworm", description=DESCRIPTION)
    from jaxworm._version import __version__

    parser.add_argument("--version", action="version", version=f"jaxworm {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)
    sub.required = True
    return parser, sub


def command_list_parser() -> argparse.ArgumentParser:
    """The first parser: the commands with their help, each taking any arguments (not parsed here)."""
    parser, sub = _top_parser()
    for name in COMMAND_MODULES:
        for command, text in importlib.import_module(f"jaxworm.cli.{name}").COMMANDS.items():
            sub.add_parser(command, help=text, add_help=False)
    return parser


def build_parser(modules=None) -> argparse.ArgumentParser:
    """The full parser of the commands of ``modules`` (default: every command; that imports them all)."""
    parser, sub = _top_parser()
    for name in COMMAND_MODULES if modules is None else modules:
        importlib.import_module(f"jaxworm.cli.{name}").register(sub)
    parser.commands = sub.choices  # each sub-command's own parser, for its own errors
    return parser


def _unrecognized(parser: argparse.ArgumentParser, extra: list[str]) -> str:
    """The error for arguments a sub-command does not take, with the nearest option it does take."""
    import difflib

    options = [o for action in parser._actions for o in action.option_strings if o.startswith("--")]
    hints = []
    for word in extra:
        if word.startswith("--"):
            close = difflib.get_close_matches(word.split("=", 1)[0], options, n=1, cutoff=0.6)
            if close:
                hints.append(f"{word.split('=', 1)[0]}: did you mean {close[0]}?")
    return f"unrecognized arguments: {' '.join(extra)}" + (f" ({'; '.join(hints)})" if hints else "")


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else [str(a) for a in argv]
    first, _ = command_list_parser().parse_known_args(argv)  # --help, --version and a bad command end here
    _configure_xla()
    from ._common import UsageError

    parser = build_parser([_commands()[first.command]])
    args, extra = parser.parse_known_args(argv)
    _enable_compile_cache()
    if extra:  # said by the sub-command's parser: ``jaxworm CMD: error: ...``, with a hint
        command = parser.commands[args.command]
        command.error(_unrecognized(command, extra))
    from jaxworm.io.tables import git_commit

    git_commit()  # read (and kept) as the command starts: a long run's record names the code it started with
    try:
        return int(args.func(args) or 0)
    except (UsageError, ValueError, OSError) as exc:
        print(f"jaxworm {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"jaxworm {args.command}: interrupted", file=sys.stderr)
        return 130
