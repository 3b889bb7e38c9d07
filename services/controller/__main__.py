"""``python -m services.controller``."""

import sys

from services.controller.service import ControllerService

sys.exit(ControllerService.main())
