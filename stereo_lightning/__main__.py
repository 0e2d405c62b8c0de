"""``python -m stereo_lightning <job> …``: the same front door as the ``stereo-lightning``
console command, every job included (fit, validate, test, predict, render, classical, …)."""

import sys

from stereo_lightning.console import main

if __name__ == "__main__":
    sys.exit(main())
