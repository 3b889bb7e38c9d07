"""``python -m services.estimator``."""

import sys

from services.estimator.service import main

sys.exit(main())
