"""``python -m services.estimator``."""

import sys

from services.estimator.service import EstimatorService

sys.exit(EstimatorService.main())
