"""``python -m services.model_store``."""

import sys

from services.model_store.service import main

sys.exit(main())
