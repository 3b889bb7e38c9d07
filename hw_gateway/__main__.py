"""``python -m hw_gateway``: the gateway process (settings from ``RMAE_GATEWAY_*``, ``RMAE_*``)."""

import sys

from hw_gateway.service import main

sys.exit(main())
