import numpy as np
import pytest
import torch

from conftest import train_config
from depthnav.config import PreprocessConfig
from depthnav.errors import DepthnavError
from depthnav.learn.checkpoint import build_model
from depthnav.learn.model import loss_fn, scores
from depthnav.learn.preprocess import Preprocess
from depthnav.learn.weights import IMAGENET_FILE, load_alexnet_weights

H, W = 120, 140


def _stats():
    mean = np.full((H, W), 2.0)
    std = np.full((H, W), 0.5)
    valid = np.ones((H, W))
    valid[0, 0] = 0.0  # never valid
    std[1, 1] = 0.0    # never varies
    return mean, std, valid


def test_preprocess_fills_normalises_resizes_and_copies():
    mean, std, valid = _stats()
    pre = Preprocess(mean, std, valid, PreprocessConfig(), resize=False, channels=1)
    depth = torch.full((2, H, W), 3.0)
    depth[0, 5, 5] = float("nan")
    depth[:, 0, 0] = float("nan")
    x = pre(depth)
    assert x.shape == (2, 1, H, W)
    assert x[1, 0, 10, 10] == pytest.approx((3.0 - 2.0) / 0.5)
    assert x[0, 0, 5, 5] == pytest.approx((5.0 - 2.0) / 0.5)   # NaN -> fill 5 m
    assert x[0, 0, 0, 0] == 0.0                                  # never-valid pixel -> 0
    assert x[0, 0, 1, 1] == pytest.approx((3.0 - 2.0) / 0.01)   # std floored at min_std
    big = Preprocess(mean, std, valid, PreprocessConfig(), resize=True, channels=3)(depth[:, None])
    assert big.shape == (2, 3, 227, 227) and torch.equal(big[:, 0], big[:, 2])


@pytest.mark.parametrize("head, shape", [("regression", (3,)), ("best_angle", (3, 51)),
                                         ("collision_free", (3, 51, 2))])
@pytest.mark.parametrize("arch", ["compact", "alexnet"])
def test_heads_have_the_papers_shapes(arch, head, shape):
    torch.manual_seed(0)
    model = build_model(train_config(arch=arch, head=head), *_stats(), 51, None).eval()
    assert model.head[-1].in_features == 1024
    logits = model(torch.rand(3, H, W) * 4 + 0.5)
    assert logits.shape == shape
    target = {"regression": torch.zeros(3), "best_angle": torch.tensor([0, 5, 50]),
              "collision_free": torch.randint(0, 2, (3, 51))}[head]
    assert torch.isfinite(loss_fn(logits, target, head))
    s = scores(logits, head)
    if head != "regression":
        assert s.shape == (3, 51) and bool(((s >= 0) & (s <= 1)).all())
    if head == "best_angle":
        assert torch.allclose(s.sum(1), torch.ones(3))


def test_imagenet_weights_come_from_the_torch_hub_cache(imagenet_home):
    state = load_alexnet_weights("imagenet")
    saved = torch.load(imagenet_home / "hub" / "checkpoints" / IMAGENET_FILE, weights_only=True)
    assert torch.equal(state["features.0.weight"], saved["features.0.weight"])
    model = build_model(train_config(), *_stats(), 51, state)
    assert torch.equal(model.backbone.features[0].weight, saved["features.0.weight"])
    assert torch.equal(model.backbone.fc[4].weight, saved["classifier.4.weight"])  # fc7 kept


def test_missing_imagenet_weights_offline_name_the_file(tmp_path, monkeypatch):
    monkeypatch.setenv("TORCH_HOME", str(tmp_path))
    with pytest.raises(DepthnavError) as err:
        load_alexnet_weights("imagenet")
    message = str(err.value)
    assert IMAGENET_FILE in message and str(tmp_path) in message and "--weights none" in message
    assert "\n" not in message


def test_corrupt_and_foreign_weight_files(tmp_path):
    bad = tmp_path / "bad.pth"
    bad.write_bytes(b"\x00not a torch file")
    with pytest.raises(DepthnavError, match="corrupt or truncated"):
        load_alexnet_weights(str(bad))
    other = tmp_path / "other.pth"
    torch.save({"weight": torch.zeros(2)}, other)
    with pytest.raises(DepthnavError, match="not a torchvision AlexNet state dict"):
        load_alexnet_weights(str(other))
    with pytest.raises(DepthnavError, match="does not exist"):
        load_alexnet_weights(str(tmp_path / "none.pth"))
    assert load_alexnet_weights("none") is None
