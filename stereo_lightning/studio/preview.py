"""A quick look at a rendered dataset: a contact sheet and the label distributions.

    python -m stereo_lightning.studio.preview --data datasets/NAME [--out reports/NAME]

writes ``samples.png`` (left, right and |L − R| for a few samples, the last frame of each
chosen sequence) and ``positions.png`` (histograms of x, y and z like thesis figures 4, 6, 12
and 14; for sequences the label, i.e. the last frame). Needs matplotlib and Pillow; never bpy.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

from stereo_lightning.console import program
from stereo_lightning.dataset import Dataset
from stereo_lightning.dataset.manifest import ManifestError
from stereo_lightning.errors import exit_on_input_error
from stereo_lightning.output_guard import refuse_destructive_output


def _load_rgb(data: Dataset, relative: str) -> np.ndarray:
    """One of the dataset's images as RGB, checked against its frame record as it is read."""
    import io

    from PIL import Image

    with Image.open(io.BytesIO(data.image_bytes(relative))) as image:
        return np.asarray(image.convert("RGB"))


def label_rows(manifest) -> list[dict]:
    """One row per sequence: its last frame (the label frame). A label that is not a finite
    number is refused, naming its sample: a histogram of it has no range to draw."""
    rows = manifest.to_pylist()
    for row in rows:
        bad = next((axis for axis in "xyz" if not np.isfinite(row[axis])), None)
        if bad is not None:
            raise ManifestError(
                f"sample {row['sample_id']}: label {bad} = {row[bad]} is not a finite number"
            )
    last = {}
    for row in rows:
        current = last.get(row["sequence_id"])
        if current is None or row["frame_index"] > current["frame_index"]:
            last[row["sequence_id"]] = row
    return [last[key] for key in sorted(last)]


def contact_sheet(root: Path, rows: list[dict], path: Path, samples: int, seed: int = 0) -> None:
    import matplotlib

    matplotlib.use("agg")
    import matplotlib.pyplot as plt

    from stereo_lightning.evaluation.plots import save_figure

    chosen = np.random.default_rng(seed).choice(len(rows), min(samples, len(rows)), replace=False)
    chosen = sorted(int(i) for i in chosen)
    figure, axes = plt.subplots(len(chosen), 3, figsize=(9, 1.9 * len(chosen)), squeeze=False)
    for line, index in zip(axes, chosen, strict=True):
        row = rows[index]
        left, right = (_load_rgb(Dataset(root), row[side]) for side in ("left_path", "right_path"))
        difference = np.abs(left.astype(np.int16) - right.astype(np.int16)).astype(np.uint8)
        for ax, image, title in zip(
            line, (left, right, difference), ("left", "right", "|L − R|"), strict=True
        ):
            ax.imshow(image)
            ax.set_xticks([])
            ax.set_yticks([])
            ax.set_title(title, fontsize=8)
        line[0].set_ylabel(
            f"#{row['sample_id']} {row['split']}\n"
            f"({row['x']:.2f}, {row['y']:.2f}, {row['z']:.2f}) m",
            fontsize=7,
        )
    figure.tight_layout()
    save_figure(figure, path)


def position_histograms(rows: list[dict], path: Path, title: str) -> None:
    import matplotlib

    matplotlib.use("agg")
    import matplotlib.pyplot as plt

    from stereo_lightning.evaluation.plots import save_figure

    figure, axes = plt.subplots(1, 3, figsize=(11, 3.2))
    for ax, axis in zip(axes, "xyz", strict=True):
        values = np.array([row[axis] for row in rows])
        ax.hist(values, bins=min(50, max(5, len(values) // 20)), color="tab:blue")
        ax.set_xlabel(f"{axis} (m)")
        ax.set_title(f"{axis}: {values.min():.1f} to {values.max():.1f} m", fontsize=9)
    axes[0].set_ylabel("samples")
    figure.suptitle(f"{title}: {len(rows)} labels", fontsize=10)
    figure.tight_layout()
    save_figure(figure, path)


@exit_on_input_error
def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog=program("python -m stereo_lightning.studio.preview"),
        description=__doc__.split("\n\n")[0],
    )
    parser.add_argument("--data", required=True, help="a rendered dataset folder")
    parser.add_argument("--out", help="where to write the PNGs (default reports/<name>)")
    parser.add_argument("--samples", type=int, default=4, help="rows of the contact sheet")
    args = parser.parse_args(argv)
    root = Path(args.data)
    card = Dataset(root).card(required=False)
    if card is None:
        raise ManifestError(f"{root}: no dataset.json (not a rendered dataset)")
    manifest = Dataset(root).manifest()
    out = Path(args.out) if args.out else Path("reports") / card["name"]
    refuse_destructive_output(out, [root], folder=True)
    rows = label_rows(manifest)  # refused before anything is written
    out.mkdir(parents=True, exist_ok=True)
    contact_sheet(root, rows, out / "samples.png", args.samples)
    position_histograms(rows, out / "positions.png", card["name"])
    print(f"preview: wrote {out / 'samples.png'} and {out / 'positions.png'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
