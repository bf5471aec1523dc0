"""``python -m refgov.rt [DIR]``: the emulated experiment's table and figures."""

import sys

from refgov.rt.experiment import _experiment_main

sys.exit(_experiment_main(sys.argv[1:]))
