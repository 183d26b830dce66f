"""``python -m blend_rl.report``: runs :func:`blend_rl.report.cli.main`."""

import sys

from blend_rl.report.cli import main

sys.exit(main())
