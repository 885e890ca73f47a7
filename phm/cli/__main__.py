"""``python -m phm.cli ...``, the same as the ``phm`` command."""

import sys

from phm.cli import main

sys.exit(main())
