"""``python -m mjhop.analysis.cli``: the same as ``mjhop-analyse``."""

import sys

from mjhop.analysis.cli import main

sys.exit(main())
