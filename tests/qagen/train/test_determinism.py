"""What is bit-identical (docs/train-results.md, "Determinism"): the same command on the same
machine under the same kernel path gives the same weights and losses, whichever process runs
it; the kernel path (ATEN_CPU_CAPABILITY) is part of "the same machine"."""

from __future__ import annotations

from ...extras import need

need("train")  # before any import that loads torch or transformers

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

pytestmark = pytest.mark.train

ROOT = Path(__file__).resolve().parents[3]

RUN = """
import hashlib, json, sys
import torch
from qagen.train.checkpoint import load_checkpoint
from qagen.train.config import TrainConfig
from qagen.train.trainer import train
cfg = TrainConfig(release=sys.argv[1], replay=sys.argv[2], out=sys.argv[3], epochs=2, batch_size=8,
                  questions_per_type=2, threads=1, progress=False)
res = train(cfg)
sd = load_checkpoint(cfg.out).model.state_dict()
digest = hashlib.sha256(b"".join(sd[k].numpy().tobytes() for k in sorted(sd))).hexdigest()
print(json.dumps({"losses": [h["loss"] for h in res["history"]], "weights": digest,
                  "capability": torch.backends.cpu.get_cpu_capability()}))
"""


def _run(corpus, out: Path, capability: str | None) -> dict:
    release, replay = corpus
    env = {k: v for k, v in os.environ.items() if k != "ATEN_CPU_CAPABILITY"}
    env["PYTHONPATH"] = os.pathsep.join([str(ROOT), env.get("PYTHONPATH", "")])
    if capability:
        env["ATEN_CPU_CAPABILITY"] = capability
    r = subprocess.run(
        [sys.executable, "-c", RUN, str(release), str(replay), str(out)],
        env=env, capture_output=True, text=True, timeout=600,
    )  # fmt: skip
    assert r.returncode == 0, r.stderr[-2000:]
    return json.loads(r.stdout.strip().splitlines()[-1])


@pytest.mark.parametrize("capability", [None, "default"])
def test_the_same_command_twice_gives_the_same_bits(corpus, tmp_path, capability):
    first = _run(corpus, tmp_path / "a", capability)
    second = _run(corpus, tmp_path / "b", capability)
    assert first == second
    if capability:
        assert first["capability"].lower() == capability  # the setting reached torch's dispatcher
