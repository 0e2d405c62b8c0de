import sys

from stereo_lightning.tracking.cli import main

sys.exit(main())
