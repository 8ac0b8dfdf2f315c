"""``python -m service.batch MANIFEST --out DIR ...``: the same as ``grasp-planner batch``."""

import sys

from service.batch.run import main

sys.exit(main())
