"""``python -m salamander_rt`` is the ``salamander-rt`` command."""

import sys

from salamander_rt.cli import main

sys.exit(main())
