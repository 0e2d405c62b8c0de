"""``python -m stereo_lightning fit|validate|test|predict --config configs/train/….yaml``."""

import sys

from stereo_lightning.cli import main

if __name__ == "__main__":
    sys.argv[0] = "python -m stereo_lightning"  # not "__main__.py" in the help
    main()
