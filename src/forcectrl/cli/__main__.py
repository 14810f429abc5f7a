"""``python -m forcectrl.cli``: the ``forcectrl`` command."""

import sys

from forcectrl.cli.commands import main

sys.exit(main())
