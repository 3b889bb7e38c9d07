"""``python -m services.learner``."""

import sys

from services.learner.service import main

sys.exit(main())
