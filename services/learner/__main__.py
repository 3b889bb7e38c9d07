"""``python -m services.learner``."""

import sys

from services.learner.service import LearnerService

sys.exit(LearnerService.main())
