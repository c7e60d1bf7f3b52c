"""``python -m fimrs``: the ``fimrs`` command line (:mod:`fimrs.cli`)."""

import sys

from fimrs.cli import main

if __name__ == "__main__":  # pragma: no branch
    sys.exit(main())
