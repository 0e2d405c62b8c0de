import sys

from stereo_lightning.evaluation.cli import main

sys.exit(main())
