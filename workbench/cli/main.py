"""``workbench synthesize|check|simulate|tune ...``: the one console script.

Each subcommand is the ``main(argv)`` of its module in :mod:`workbench.cli`
(the same function as ``python -m workbench.synthesize`` etc.), given the
rest of the command line unchanged, and its exit status is the script's.
The subcommand's module is imported only once it is chosen, with
:func:`importlib.import_module`: ``workbench simulate --help`` does not pay for
the synthesis stack (cvxpy), ``workbench --help`` for any of them.
"""

from __future__ import annotations

import argparse
import importlib
import importlib.metadata
import sys

__all__ = ["main", "COMMANDS"]

# subcommand -> (module of its main, one line for ``workbench --help``)
COMMANDS = {
    "synthesize": ("workbench.cli.synthesize", "H-infinity design, verified, reduced, analysed, validated"),
    "check": ("workbench.cli.check", "compare a re-synthesis with [requirements] and the baseline"),
    "simulate": ("workbench.cli.simulate", "one named scenario in the closed-loop simulator"),
    "tune": ("workbench.cli.tune", "tune the supervisor and G_m (resumable batch job)"),
}


def version() -> str:
    """The installed distribution's version (``"unknown"`` when run from a checkout that is not installed)."""
    try:
        return importlib.metadata.version("workbench")
    except importlib.metadata.PackageNotFoundError:
        return "unknown"


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="workbench",
        description="Hybrid H-infinity / MRAC workbench (Zhang, Alleyne & Zheng 2005). "
                    "`workbench COMMAND --help` shows a command's options.",
        epilog="The same commands run as `python -m workbench.COMMAND`.",
        formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--version", action="version", version=f"workbench {version()}")
    sub = p.add_subparsers(dest="command", metavar="COMMAND", title="commands")
    for name, (_, help_) in COMMANDS.items():
        # the subcommand parses its own arguments: add_help=False keeps --help for it
        sub.add_parser(name, help=help_, add_help=False)
    return p


def main(argv=None) -> int:
    """Run ``workbench ARGS``; returns the exit status.

    Parameters
    ----------
    argv : list of str, optional
        The arguments after ``workbench`` (default ``sys.argv[1:]``).

    Returns
    -------
    int
        The subcommand's exit status; 0 for ``--help``/``--version``; argparse's
        usage-error status (2, as for any bad argument) for an unknown or missing command.
    """
    argv = list(sys.argv[1:] if argv is None else argv)
    parser = build_parser()
    if argv and argv[0] in COMMANDS:
        module = importlib.import_module(COMMANDS[argv[0]][0])
        try:
            return module.main(argv[1:])
        except SystemExit as exc:  # the subcommand's argparse: --help (0) or a usage error (2)
            return int(exc.code or 0)
    try:
        parser.parse_args(argv)
        parser.error("a command is required: " + ", ".join(COMMANDS))
    except SystemExit as exc:      # --help, --version, or argparse's one-line usage error (status 2)
        return int(exc.code or 0)


if __name__ == "__main__":
    sys.exit(main())
