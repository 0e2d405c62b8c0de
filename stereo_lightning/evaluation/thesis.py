"""What the thesis reports, in one place: the figures the demo and the reproduction set their
own results beside (docs/thesis.md §7 lists them with their tables).

Each entry names the thesis's model and data, says the figure as the thesis gives it, and
holds it in metres where there is one number to compare with (the classical figure is an
industry estimate on other data: quoted, not a target).
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class Reported:
    what: str  # the thesis's model and data
    text: str  # the figure, as a report quotes it
    metres: float | None = None  # the test RMSE, where it is one number


REPORTED = {
    "svr": Reported("SVR (HOG + PCA), sphere, test", "114.5 cm, R² 0.9754", 1.145),
    "yolo": Reported(
        "YOLO-inspired CNN, 12–20 m bg + rot + boom, test",
        "8.36 cm (12–20 m bg+rot+boom, 46,656 pairs); 12.4 ms per prediction",
        0.0836,
    ),
    "cnn_lstm": Reported(
        "CNN-LSTM Transfer-train, 12–20 m, test",
        "1.43 cm (12–20 m, 15,625 sequences); > 300 ms per prediction",
        0.0143,
    ),
    "cnn_last_frame": Reported("CNN on each sequence's last frame", "— (not reported)"),
    "classical": Reported(
        "stereo block matching + ICP (industry figure, other data)",
        "≈ 10 cm (industry figure, other data); ≈ 90 ms pipeline at 2K",
        0.10,
    ),
    "cnn_lstm_stream": Reported("CNN-LSTM inference with cached frames", "75 ms expected"),
}

# The thesis's 12–20 m pair set: 46,656 pairs, of which its networks trained on this many.
TRAINING_PAIRS = 30_338
TRAINING_SEQUENCES = 11_952  # rnn-12-20's train split (docs/thesis.md §3)


def figure(key: str) -> str:
    """The thesis's figure for ``key`` without its latency: what a results table quotes."""
    return REPORTED[key].text.split("; ")[0]
