"""`ppl_imitation.posterior`, the stable import path of `ppl_imitation.inference.posterior`: this
module replaces itself with that one, so both names are the same module object."""

import sys

from ppl_imitation.inference import posterior

sys.modules[__name__] = posterior
