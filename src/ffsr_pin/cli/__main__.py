"""``python -m ffsr_pin.cli``: the ``ffsr-pin`` console script."""

from . import main

if __name__ == "__main__":  # not on import (tests import every module of the package)
    raise SystemExit(main())
