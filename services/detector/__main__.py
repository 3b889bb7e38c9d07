"""``python -m services.detector``."""

import sys

from services.detector.service import DetectorService

sys.exit(DetectorService.main())
