"""``python -m fps_coords.plot wok|night|report ...`` (the fps-plot command; report = fps-report)."""

import sys

from .cli import main

sys.exit(main())
