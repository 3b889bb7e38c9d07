"""``python -m hw_gateway``."""

import sys

from hw_gateway.service import GatewayService

sys.exit(GatewayService.main())
