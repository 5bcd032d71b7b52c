"""``python -m rcbht``: the ``rcbht`` command."""

import sys

from rcbht.cli import main

sys.exit(main())
