"""``python -m forcectrl.cli``: the ``forcectrl`` command."""

import sys

from forcectrl.cli.main import main

sys.exit(main())
