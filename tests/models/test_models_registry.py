"""Building by name, and weights that refuse to load into another architecture."""

import pytest
import torch

from stereo_lightning.models import (
    CNN_NAMES,
    ArchitectureMismatch,
    ModelError,
    UnknownArchitecture,
    architecture_of,
    build_cnn,
    build_cnn_lstm,
    build_from_architecture,
    load_model,
    load_weights,
)
from stereo_lightning.models.tagging import TAG_KEY


def lightning_checkpoint(module, prefix="model."):
    """What a LightningModule holding the network as ``self.model`` saves."""
    state = {prefix + key: value for key, value in module.state_dict().items()}
    return {"state_dict": state, "epoch": 3, "hyper_parameters": {"lr": 1e-3}}


def test_every_name_builds_and_unknown_names_fail_in_one_line():
    assert set(CNN_NAMES) == {"small", "medium", "large", "yolo", "yolo_strided", "tiny"}
    with torch.device("meta"):
        for name in CNN_NAMES:
            assert build_cnn(name).name == name
        assert build_cnn("YOLO-Strided").name == "yolo_strided"
    with pytest.raises(UnknownArchitecture, match="unknown CNN 'resnet'"):
        build_cnn("resnet")
    with pytest.raises(UnknownArchitecture, match="unknown CNN-LSTM variant"):
        build_cnn_lstm("tiny", "half_train", hidden=8)


def test_thesis_cnns_have_fixed_input_sizes():
    with pytest.raises(ArchitectureMismatch, match=r"yolo is defined for input \(3, 180, 320\)"):
        build_cnn("yolo", input_size=(3, 90, 160))


def test_variants_demand_the_right_weights():
    with pytest.raises(ModelError, match="transfer_train needs the trained CNN"):
        build_cnn_lstm("tiny", "transfer_train", hidden=8)
    with pytest.raises(ModelError, match="full_train starts from random"):
        build_cnn_lstm("tiny", "full_train", build_cnn("tiny").state_dict(), hidden=8)


def test_weights_of_another_cnn_are_refused_naming_both():
    with torch.device("meta"):
        yolo_weights = build_cnn("yolo").state_dict()
        strided = build_cnn("yolo_strided")
    with pytest.raises(ArchitectureMismatch) as error:
        load_weights(strided, yolo_weights)
    message = str(error.value)
    assert "yolo@3x180x320" in message and "yolo_strided@3x180x320" in message
    assert "\n" not in message


def test_plain_load_state_dict_refuses_too_and_leaves_the_network_untouched():
    # The path Lightning's own checkpoint loading takes.
    small_input = build_cnn("tiny", input_size=(3, 36, 64))
    large_input = build_cnn("tiny", input_size=(3, 72, 128))
    before = {k: v.clone() for k, v in large_input.state_dict().items()}
    with pytest.raises(ArchitectureMismatch, match=r"tiny@3x36x64.*tiny@3x72x128"):
        large_input.load_state_dict(small_input.state_dict())
    for key, value in large_input.state_dict().items():
        assert torch.equal(value, before[key]), key


def test_lightning_and_compile_prefixes_are_found():
    trained = build_cnn("tiny")
    checkpoint = lightning_checkpoint(trained, prefix="model._orig_mod.")
    assert architecture_of(checkpoint) == "tiny@3x36x64"
    model = build_cnn_lstm("tiny", "transfer_static", checkpoint, hidden=8)
    assert torch.equal(model.cnn.features[0].weight, trained.features[0].weight)


def test_the_cnn_of_a_cnn_lstm_checkpoint_can_seed_another_cnn_lstm():
    source = build_cnn_lstm("tiny", "full_train", hidden=8)
    checkpoint = lightning_checkpoint(source)
    assert architecture_of(checkpoint) == "cnn_lstm[tiny@3x36x64,h8,t4]"
    cnn = build_cnn("tiny")
    load_weights(cnn, checkpoint)
    assert torch.equal(cnn.regressor[-1].weight, source.cnn.regressor[-1].weight)


def test_a_cnn_checkpoint_is_not_a_cnn_lstm():
    cnn_checkpoint = lightning_checkpoint(build_cnn("tiny"))
    target = build_cnn_lstm("tiny", "full_train", hidden=8)
    with pytest.raises(ArchitectureMismatch, match=r"for tiny@3x36x64, this network is cnn_lstm"):
        load_weights(target, cnn_checkpoint)


def test_another_hidden_size_is_another_architecture():
    source = build_cnn_lstm("tiny", "full_train", hidden=8)
    target = build_cnn_lstm("tiny", "full_train", hidden=16)
    with pytest.raises(ArchitectureMismatch, match=r"h8.*h16"):
        load_weights(target, source.state_dict())


def test_untagged_thesis_weights_are_recognised_by_their_shapes():
    with torch.device("meta"):
        yolo = build_cnn("yolo")
        untagged = {k: v for k, v in yolo.state_dict().items() if not k.endswith(TAG_KEY)}
        assert architecture_of(untagged) == "yolo@3x180x320"
        load_weights(build_cnn("yolo"), untagged)
        with pytest.raises(ArchitectureMismatch, match="weights are for yolo@"):
            load_weights(build_cnn("medium"), untagged)
    assert architecture_of({"foo.weight": torch.zeros(2)}) == "unknown"


def test_load_model_rebuilds_a_checkpoint_from_its_tag(tmp_path):
    torch.manual_seed(0)
    source = build_cnn_lstm("tiny", "full_train", hidden=8).eval()
    path = tmp_path / "epoch=3.ckpt"
    torch.save(lightning_checkpoint(source), path)
    restored = load_model(path)
    assert restored.architecture == source.architecture
    frames = torch.rand(2, 4, 3, 36, 64)
    with torch.no_grad():
        assert torch.equal(restored(frames), source(frames))


def test_unreadable_checkpoints_fail_in_one_line(tmp_path):
    with pytest.raises(ModelError, match="does not exist"):
        load_model(tmp_path / "missing.ckpt")
    truncated = tmp_path / "truncated.ckpt"
    torch.save(build_cnn("tiny").state_dict(), truncated)
    truncated.write_bytes(truncated.read_bytes()[:100])
    with pytest.raises(ModelError, match="not readable"):
        load_model(truncated)
    foreign = tmp_path / "resnet.pt"
    torch.save({"conv1.weight": torch.zeros(4, 3, 7, 7)}, foreign)
    with pytest.raises(ArchitectureMismatch, match="no architecture this project builds"):
        load_model(foreign)


def test_tags_round_trip_through_build_from_architecture():
    for tag in ("tiny@3x40x80", "cnn_lstm[tiny@3x36x64,h8,t4]"):
        assert build_from_architecture(tag).architecture == tag
    with pytest.raises(UnknownArchitecture):
        build_from_architecture("vgg16")
