"""Stand-ins for tests and benchmarks: a tiny dataset in the studio's on-disk layout, drawn in
numpy without Blender (``fake_dataset``)."""

from stereo_lightning.testing.fake_dataset import (
    manifest_row,
    project_disc,
    record_frames,
    write_card_only,
    write_fake_dataset,
    write_manifest,
)

__all__ = [
    "manifest_row",
    "project_disc",
    "record_frames",
    "write_card_only",
    "write_fake_dataset",
    "write_manifest",
]
