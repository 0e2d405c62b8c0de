"""The thesis's reported figures are kept once and quoted the same everywhere."""

from stereo_lightning.evaluation.thesis import REPORTED, TRAINING_PAIRS, figure


def test_every_report_quotes_the_one_table():
    from stereo_lightning.pipelines import demo, formatting

    assert formatting.THESIS_M["yolo"] == REPORTED["yolo"].metres == 0.0836
    assert formatting.THESIS_TEXT["yolo"] == figure("yolo") and "8.36 cm" in figure("yolo")
    assert "ms" not in figure("cnn_lstm")  # a results table quotes the error, not the latency
    assert demo.THESIS["yolo"] == (REPORTED["yolo"].what, REPORTED["yolo"].text)
    assert TRAINING_PAIRS == 30_338
