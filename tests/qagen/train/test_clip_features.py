"""scripts/clip_features.py with a stand-in image tower (no CLIP weights here): layout and reading back."""

from __future__ import annotations

from ...extras import need

need("train")  # before any import that loads torch or transformers

import numpy as np
import pytest
import torch
from PIL import Image

from qagen.train.features import PrecomputedFeatures

from ...scripts import load_script

pytestmark = pytest.mark.train



def _script():
    return load_script("scripts/clip_features.py")


class FakeVisual(torch.nn.Module):
    """Shaped like CLIP RN50's tower: a stem, ``layer4`` giving C×7×7, then pooling."""

    def __init__(self, channels=16):
        super().__init__()
        self.stem = torch.nn.AvgPool2d(32)  # 224 → 7
        self.layer4 = torch.nn.Conv2d(3, channels, 1)
        self.attnpool = torch.nn.AdaptiveAvgPool2d(1)

    def forward(self, x):
        return self.attnpool(self.layer4(self.stem(x))).flatten(1)


def test_preprocess_is_clip_shaped():
    m = _script()
    x = m.preprocess(Image.new("RGB", (300, 200), (255, 255, 255)))
    assert x.shape == (3, 224, 224) and x.dtype == np.float32
    assert np.allclose(x[:, 0, 0], (1 - m.CLIP_MEAN) / m.CLIP_STD, atol=1e-5)


def test_writes_layout_that_precomputed_reads(tmp_path):
    m = _script()
    for split, ep, n in (("train", "trial_a", 3), ("train", "trial_b", 2), ("valid_seen", "trial_c", 1)):
        d = tmp_path / "frames" / split / "task-x" / ep / "raw_images"
        d.mkdir(parents=True)
        for k in range(n):
            Image.new("RGB", (300, 300), (40 * k, 0, 0)).save(d / f"{k:09d}.jpg")
    visual = FakeVisual().eval()
    out = tmp_path / "feats"
    assert m.run(tmp_path / "frames", out, visual, ["train", "valid_seen"], "alfred", batch_size=2) == 3
    assert m.run(tmp_path / "frames", out, visual, ["train"], "alfred") == 0  # existing outputs are kept
    t = torch.load(out / "train/trial_a.pt", weights_only=True)
    assert t.shape == (3, 16, 7, 7)
    # frames in name order: the third (reddest) frame differs from the first
    assert not torch.allclose(t[0], t[2])
    src = PrecomputedFeatures(out, max_frames=2, pool="pick")
    assert src.infer_shape("train", [("trial_a", "")]) == (16, 7, 7)
    assert src.frames("train", "trial_a").shape == (2, 16, 7, 7)
    assert src.frames("valid_seen", "trial_c").shape == (1, 16, 7, 7)
