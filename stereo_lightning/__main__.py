"""``python -m stereo_lightning fit|validate|test|predict --config configs/train/….yaml``."""

from stereo_lightning.cli import main

if __name__ == "__main__":
    main()
