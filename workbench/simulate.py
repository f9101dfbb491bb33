"""``python -m workbench.simulate``: the entry point documented in the README (see :mod:`workbench.cli.simulate`)."""

from workbench.cli.simulate import main

__all__ = ["main"]

if __name__ == "__main__":
    raise SystemExit(main())
