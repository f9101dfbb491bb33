"""``python -m workbench.synthesize``: the entry point documented in the README (see :mod:`workbench.cli.synthesize`)."""

from workbench.cli.synthesize import main

__all__ = ["main"]

if __name__ == "__main__":
    raise SystemExit(main())
