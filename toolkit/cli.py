"""The ``grasptk`` entry point: a thin dispatcher over ``toolkit.commands.<name>`` modules.

Each command module exposes ``HELP`` (one line), ``configure(parser)`` (adds its arguments) and
``run(args) -> int``. Modules are imported only when their command runs, so ``grasptk --help``
stays fast.

One place turns user-facing failures into one line on stderr and exit code 2: a
:class:`toolkit.errors.UserError` (bad usage or input, naming the file), and what the machine
refuses (:class:`OSError`: a missing file, permission denied, an output path under a file, a full
or read-only disk), undecodable text and input nested too deeply for the parsers. Anything else is
a bug and keeps its traceback. ``GRASPTK_TRACEBACK=1`` shows the traceback of the caught ones too.
"""

from __future__ import annotations

import argparse
import errno
import importlib
import os
import sys

from toolkit import __version__
from toolkit.errors import UserError

# command name -> module under toolkit.commands
COMMANDS: dict[str, str] = {
    "info": "info",
    "split": "split",
    "eval": "eval",
    "synth": "synth",
    "convert": "convert",
    "train": "train",
    "tune": "tune",
    "export": "export",
    "predict": "predict",
    "plan": "plan",
    "bench": "bench",
    "demo": "demo",
    "compare": "compare",
    "import": "import_model",
    "calibrate": "calibrate",
}


def _available() -> dict[str, str]:
    """Commands whose module exists (a command lands with its module)."""
    out = {}
    for name, mod in COMMANDS.items():
        if importlib.util.find_spec(f"toolkit.commands.{mod}") is not None:
            out[name] = mod
    return out


def build_parser(load: str | None = None) -> argparse.ArgumentParser:
    """The top-level parser; only the ``load`` command's module is imported and configured."""
    parser = argparse.ArgumentParser(prog="grasptk", description="Robotic-grasp research toolkit.")
    parser.add_argument("--version", action="version", version=f"grasptk {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name, mod in _available().items():
        if name == load:
            module = importlib.import_module(f"toolkit.commands.{mod}")
            p = sub.add_parser(name, help=module.HELP, description=module.HELP)
            module.configure(p)
            p.set_defaults(_run=module.run)
        else:
            sub.add_parser(name, help=_help_line(mod), add_help=False)
    return parser


def _help_line(mod: str) -> str:
    """First line of a command module's HELP without importing heavy code (modules keep imports lazy)."""
    try:
        return importlib.import_module(f"toolkit.commands.{mod}").HELP
    except Exception as exc:  # pragma: no cover - a broken module must not break --help
        return f"(unavailable: {exc})"


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    command = next((a for a in argv if not a.startswith("-")), None)
    parser = build_parser(load=command)
    args = parser.parse_args(argv)
    if not getattr(args, "_run", None):
        parser.print_help()
        return 0 if not argv or argv[0] in ("-h", "--help") else 2
    try:
        return int(args._run(args) or 0)
    except KeyboardInterrupt:  # pragma: no cover
        print("interrupted", file=sys.stderr)
        return 130
    except (UserError, OSError, UnicodeDecodeError, RecursionError) as exc:
        if os.environ.get("GRASPTK_TRACEBACK") == "1":
            raise
        print(f"grasptk {args.command}: error: {describe_failure(exc)}", file=sys.stderr)
        return 2


def describe_failure(exc: BaseException) -> str:
    """One line for a failure the user can act on (see the module docstring)."""
    if isinstance(exc, UserError):
        return str(exc)
    if isinstance(exc, OSError):
        what = exc.strerror or str(exc) or type(exc).__name__
        if exc.errno == errno.ENOSPC:
            what = "no space left on the device (free some space and run again; finished work is kept)"
        elif exc.errno == errno.EEXIST and exc.filename is not None and not os.path.isdir(exc.filename):
            what = "is a file where a folder is needed"
        elif exc.errno == errno.ENOTDIR:
            what = "a part of this path is a file, not a folder"
        elif exc.errno in (errno.EACCES, errno.EPERM, errno.EROFS):
            what = f"{what} (choose a folder you can write to)"
        names = [str(n) for n in (exc.filename, exc.filename2) if n is not None]
        return f"{' -> '.join(names)}: {what}" if names else what
    if isinstance(exc, UnicodeDecodeError):
        return f"input is not UTF-8 text ({exc.reason} at byte {exc.start})"
    return "input nested too deeply to parse"


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
