import sys

from stereo_lightning.classical.cli import main

sys.exit(main())
