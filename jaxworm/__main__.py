"""``python -m jaxworm``: the same as the ``jaxworm`` command."""

import sys

from .cli import main

sys.exit(main())
