"""CLIP ResNet-50 last-conv features (2048×7×7 per frame) for ``--features precomputed``.

Reads frames from a folder, runs the image tower of a CLIP RN50 loaded from a LOCAL weights
file (open_clip; nothing is downloaded), keeps the output of its last residual stage
(``visual.layer4``: 2048×7×7 for 224×224 input, before attention pooling), and writes one
tensor per episode: ``<out>/<split>/<episode_id>.pt``, float ``[T, 2048, 7, 7]`` in frame-name
order — the layout ``qagen.train.features.PrecomputedFeatures`` reads.

Frame folders (``--layout``):
  episode: ``<frames>/<split>/<episode_id>/*.jpg|png``
  alfred:  ``<frames>/<split>/<task>/<trial_id>/raw_images/*.jpg`` (ALFRED's full dataset;
           the trial folder name is the episode id)

Example:
  python scripts/clip_features.py --frames data/frames --out data/clip_rn50 \\
      --weights ~/models/RN50.pt --layout alfred --splits train,valid_seen,valid_unseen

Preprocessing is CLIP's (bicubic resize of the short side to 224, center crop, CLIP mean/std),
done with Pillow and numpy. Episodes whose output exists are skipped, so a run can resume.
Needs ``pip install open_clip_torch`` (not a qagen dependency).
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import torch
from PIL import Image
from tqdm.auto import tqdm

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from qagen.plumbing.fileio import atomic_path  # noqa: E402

CLIP_MEAN = np.array([0.48145466, 0.4578275, 0.40821073], dtype=np.float32)
CLIP_STD = np.array([0.26862954, 0.26130258, 0.27577711], dtype=np.float32)
IMAGE_SUFFIXES = (".jpg", ".jpeg", ".png")


def preprocess(img: Image.Image, size: int = 224) -> np.ndarray:
    """CLIP's transform: short side → size (bicubic), center crop, [0, 1], normalise; CHW float32."""
    img = img.convert("RGB")
    w, h = img.size
    scale = size / min(w, h)
    img = img.resize((max(size, round(w * scale)), max(size, round(h * scale))), Image.BICUBIC)
    w, h = img.size
    left, top = (w - size) // 2, (h - size) // 2
    arr = np.asarray(img.crop((left, top, left + size, top + size)), dtype=np.float32) / 255.0
    return ((arr - CLIP_MEAN) / CLIP_STD).transpose(2, 0, 1)


def episodes(frames: Path, split: str, layout: str) -> Iterator[tuple[str, list[Path]]]:
    """(episode_id, sorted frame paths) for every episode folder of a split, in id order."""
    root = frames / split
    if not root.is_dir():
        raise FileNotFoundError(f"{root}: no frames for split {split}")
    if layout == "episode":
        dirs = [(d.name, d) for d in root.iterdir() if d.is_dir()]
    elif layout == "alfred":
        dirs = [(d.parent.name, d) for d in root.glob("*/*/raw_images") if d.is_dir()]
    else:
        raise ValueError(f"unknown layout {layout!r}")
    for episode_id, d in sorted(dirs):
        imgs = sorted(p for p in d.iterdir() if p.suffix.lower() in IMAGE_SUFFIXES)
        if imgs:
            yield episode_id, imgs


def load_visual(weights: Path, device: str) -> torch.nn.Module:
    """The RN50 image tower from a local open_clip / OpenAI checkpoint file."""
    try:
        import open_clip
    except ImportError as e:
        raise SystemExit("error: this script needs open_clip (pip install open_clip_torch)") from e
    if not weights.exists():
        raise SystemExit(f"error: {weights}: weights file not found (nothing is downloaded)")
    model = open_clip.create_model("RN50", pretrained=str(weights), device=device)
    return model.visual.eval()


@torch.no_grad()
def conv_features(visual: torch.nn.Module, images: torch.Tensor) -> torch.Tensor:
    """Output of ``visual.layer4`` (the last conv stage) for a batch of preprocessed images."""
    got: list[torch.Tensor] = []
    handle = visual.layer4.register_forward_hook(lambda _m, _i, out: got.append(out))
    try:
        visual(images)
    finally:
        handle.remove()
    return got[0]


def run(
    frames: Path,
    out: Path,
    visual: torch.nn.Module,
    splits: list[str],
    layout: str,
    batch_size: int = 64,
    device: str = "cpu",
    half: bool = False,
) -> int:
    written = 0
    for split in splits:
        for episode_id, imgs in tqdm(list(episodes(frames, split, layout)), desc=split, unit="ep"):
            target = out / split / f"{episode_id}.pt"
            if target.exists():
                continue
            feats = []
            for i in range(0, len(imgs), batch_size):
                batch = np.stack([preprocess(Image.open(p)) for p in imgs[i : i + batch_size]])
                feats.append(conv_features(visual, torch.from_numpy(batch).to(device)).cpu())
            t = torch.cat(feats)
            with atomic_path(target) as tmp:
                torch.save(t.half() if half else t.float(), tmp)
            written += 1
    return written


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(
        description=__doc__.split("\n\n")[0],
        formatter_class=argparse.RawDescriptionHelpFormatter,
        epilog=__doc__,
    )
    ap.add_argument("--frames", type=Path, required=True)
    ap.add_argument("--out", type=Path, required=True)
    ap.add_argument(
        "--weights", type=Path, required=True, help="local CLIP RN50 checkpoint (open_clip or OpenAI)"
    )
    ap.add_argument("--splits", default="train,valid_seen,valid_unseen")
    ap.add_argument("--layout", choices=("episode", "alfred"), default="episode")
    ap.add_argument("--batch-size", type=int, default=64)
    ap.add_argument("--device", default="cuda" if torch.cuda.is_available() else "cpu")
    ap.add_argument("--half", action="store_true", help="store float16 (half the disk)")
    a = ap.parse_args(argv)
    visual = load_visual(a.weights, a.device)
    n = run(
        a.frames,
        a.out,
        visual,
        [s for s in a.splits.split(",") if s],
        a.layout,
        a.batch_size,
        a.device,
        a.half,
    )
    print(f"wrote {n} episode feature files under {a.out}")


if __name__ == "__main__":
    main()
