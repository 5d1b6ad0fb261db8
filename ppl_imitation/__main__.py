"""`python -m ppl_imitation`: the `ppl-imitation` command line."""

import sys

from ppl_imitation.cli import main

sys.exit(main())
