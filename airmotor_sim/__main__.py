"""Entry point of ``python -m airmotor_sim``."""

import sys

from airmotor_sim.cli import main

sys.exit(main())
