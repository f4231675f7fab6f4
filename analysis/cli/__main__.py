"""``python -m analysis.cli``: the same as ``mjhop-analyse``."""

import sys

from analysis.cli import main

sys.exit(main())
