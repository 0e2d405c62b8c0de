"""scripts/track_figure.py over a fake sequence set's per-frame estimates."""

import numpy as np
import pyarrow.parquet as pq

from stereo_lightning.dataset import Dataset
from stereo_lightning.evaluation.predictions import predictions_table
from stereo_lightning.testing import write_fake_dataset
from tests.helpers import load_script

track_figure = load_script("scripts/track_figure.py")


def test_the_drawn_sequences_span_the_range_and_carry_every_frames_tracks(tmp_path, capsys):
    root = write_fake_dataset(tmp_path / "seqs", kind="sequence", frames=4,
                              splits={"train": 2, "val": 2, "test": 12})  # fmt: skip
    table = Dataset(root).manifest()
    true = np.stack([table.column(a).to_numpy() for a in "xyz"], axis=1)
    sigma = np.full_like(true, 0.2)
    noisy = true + np.random.default_rng(0).normal(size=true.shape) * sigma
    frames = tmp_path / "frames.parquet"
    pq.write_table(predictions_table(table.column("sample_id").to_numpy(), noisy, true,
                                     table.column("split").to_pylist(),
                                     extra={f"sigma_{a}_m": sigma[:, k]
                                            for k, a in enumerate("xyz")}), frames)  # fmt: skip

    drawn = track_figure.trajectories(Dataset(root), frames, "test", 3)
    last = [d["truth"][-1, 0] for d in drawn]
    test_last = {}
    for row in table.to_pylist():
        if row["split"] == "test":
            test_last[row["sequence_id"]] = max(test_last.get(row["sequence_id"], 0.0), row["x"])
    assert len(drawn) == 3 and last == sorted(last)
    assert min(last) <= min(test_last.values()) + 1e-9 or len(set(test_last.values())) == 1
    for found in drawn:
        assert found["frames"].shape == found["tracked"].shape == found["smoothed"].shape == (4, 3)
        assert np.all(np.diff(found["time"]) > 0)
        # The causal track's σ shrinks as frames are fused; the first frame's is its own.
        assert np.allclose(found["tracked_sigma"][0], 0.2)
        assert np.all(found["tracked_sigma"][-1] < 0.2)

    # --sigma-scale: the bars and the band are the scaled σ's.
    scaled = track_figure.trajectories(Dataset(root), frames, "test", 3, (0.5, 1.0, 2.0))
    assert np.allclose(scaled[0]["frames_sigma"], drawn[0]["frames_sigma"] * [0.5, 1.0, 2.0])
    assert np.allclose(scaled[0]["tracked_sigma"][0], [0.1, 0.2, 0.4])

    out = tmp_path / "tracks.png"
    assert track_figure.main(["--data", str(root), "--predictions", str(frames),
                              "--sequences", "3", "--out", str(out)]) == 0  # fmt: skip
    assert out.stat().st_size > 10_000
    capsys.readouterr()
    assert track_figure.main(["--data", str(root), "--predictions", str(frames),
                              "--out", str(tmp_path / "x.jpg")]) == 2  # fmt: skip
    assert capsys.readouterr().err.count("\n") == 1
