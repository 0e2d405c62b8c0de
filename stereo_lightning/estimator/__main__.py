import sys

from stereo_lightning.estimator.cli import main

sys.exit(main())
