"""`ppl_imitation.testing`, the stable import path of `ppl_imitation.inference.testing`: this
module replaces itself with that one, so both names are the same module object."""

import sys

from ppl_imitation.inference import testing

sys.modules[__name__] = testing
