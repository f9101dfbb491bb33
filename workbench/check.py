"""``python -m workbench.check``: the entry point documented in the README (see :mod:`workbench.cli.check`)."""

from workbench.cli.check import main

__all__ = ["main"]

if __name__ == "__main__":
    raise SystemExit(main())
