"""`stereo-lightning track` over a fake sequence set's per-frame estimates."""

import numpy as np
import pyarrow.parquet as pq
import pytest

from stereo_lightning.dataset import Dataset
from stereo_lightning.evaluation.predictions import predictions_table, read_predictions
from stereo_lightning.testing import write_fake_dataset
from stereo_lightning.tracking.cli import main as track_main


@pytest.fixture(scope="module")
def sequences(tmp_path_factory):
    base = tmp_path_factory.mktemp("track")
    root = write_fake_dataset(base / "seqs", kind="sequence", frames=4,
                              splits={"train": 2, "val": 10, "test": 30})  # fmt: skip
    table = Dataset(root).manifest()
    true = np.stack([table.column(a).to_numpy() for a in "xyz"], axis=1)
    rng = np.random.default_rng(5)
    sigma = np.full_like(true, 0.2)
    noisy = true + rng.normal(size=true.shape) * sigma
    frames = base / "frames.parquet"
    pq.write_table(predictions_table(table.column("sample_id").to_numpy(), noisy, true,
                                     table.column("split").to_pylist(),
                                     extra={f"sigma_{a}_m": sigma[:, k]
                                            for k, a in enumerate("xyz")}), frames)  # fmt: skip
    return root, frames, table


def test_the_last_frame_of_each_sequence_is_tracked_and_scored_by_evaluate(sequences, tmp_path):
    root, frames, table = sequences
    out = tmp_path / "tracked.parquet"
    assert track_main(["--data", str(root), "--predictions", str(frames), "--out", str(out)]) == 0
    tracked = read_predictions(out, "tracked")
    last = table.filter(np.asarray(table.column("frame_index").to_numpy()) == 3)
    assert sorted(tracked.sample_ids.tolist()) == sorted(last.column("sample_id").to_pylist())
    per_frame = read_predictions(frames, "frames")
    index = {s: i for i, s in enumerate(per_frame.sample_ids.tolist())}
    single = per_frame.predicted[[index[s] for s in tracked.sample_ids.tolist()]]
    tracked_rmse = np.sqrt(np.mean(np.sum((tracked.predicted - tracked.true) ** 2, axis=1)))
    single_rmse = np.sqrt(np.mean(np.sum((single - tracked.true) ** 2, axis=1)))
    assert tracked_rmse < single_rmse  # four fused frames beat the last one alone
    assert np.all(tracked.sigma < 0.2)
    all_frames = tmp_path / "all.parquet"
    assert track_main(["--data", str(root), "--predictions", str(frames), "--out",
                       str(all_frames), "--all-frames", "--smooth"]) == 0  # fmt: skip
    assert pq.read_metadata(all_frames).num_rows == table.num_rows


def test_its_own_input_and_an_existing_output_are_refused(sequences, capsys):
    root, frames, _ = sequences
    for args in (["--out", str(frames), "--overwrite"], ["--out", str(frames)]):
        assert track_main(["--data", str(root), "--predictions", str(frames), *args]) == 2
        assert len(capsys.readouterr().err.strip().splitlines()) == 1


def test_a_sigma_scale_sets_the_measurement_noise_the_track_fuses(sequences, tmp_path, capsys):
    """--sigma-scale: each frame's σ times the factors before fusing; the last frame's σ
    scales with them (one frame's weight against the others' is unchanged when all scale)."""
    root, frames, _ = sequences
    base = ["--data", str(root), "--predictions", str(frames)]
    plain, scaled = tmp_path / "plain.parquet", tmp_path / "scaled.parquet"
    assert track_main([*base, "--out", str(plain)]) == 0
    assert track_main([*base, "--out", str(scaled), "--sigma-scale", "0.5", "1", "2"]) == 0
    before, after = read_predictions(plain, "plain"), read_predictions(scaled, "scaled")
    ratio = np.median(after.sigma / before.sigma, axis=0)
    assert ratio[0] < 0.9 and ratio[1] == pytest.approx(1.0) and ratio[2] > 1.1
    capsys.readouterr()
    assert track_main([*base, "--out", str(tmp_path / "x.parquet"), "--sigma-scale",
                       "0", "1", "1"]) == 2  # fmt: skip
    assert "--sigma-scale" in capsys.readouterr().err
