"""``python -m services.verifier``."""

import sys

from services.verifier.service import main

sys.exit(main())
