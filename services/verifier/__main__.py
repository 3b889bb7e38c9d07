"""``python -m services.verifier``."""

import sys

from services.verifier.service import VerifierService

sys.exit(VerifierService.main())
