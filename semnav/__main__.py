"""`python -m semnav` is the `semnav` command."""

import sys

from semnav.cli import main

sys.exit(main())
