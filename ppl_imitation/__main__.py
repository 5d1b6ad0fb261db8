"""`python -m ppl_imitation`: the `ppl-imitation` command line."""

import sys

from ppl_imitation.study.cli import main

if __name__ == "__main__":
    sys.exit(main())
