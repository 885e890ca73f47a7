"""``python -m phm.cli ...``, the same as the ``phm`` command."""

import sys

from phm.__main__ import main

sys.exit(main())
