"""``python -m lidarmap.link run|teleop|sim-robot ...``"""

import sys

from .cli import main

sys.exit(main())
