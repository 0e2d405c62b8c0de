import sys

from stereo_lightning.svr.cli import main

sys.exit(main())
