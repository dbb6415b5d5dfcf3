"""``make data``: find ALFRED json_2.1.0, or fetch the official archive when online.

Order: the given path (``$ALFRED_DATA``, else ``../shared/alfred``) if it holds the data;
else download ALFRED's ``json_2.1.0.7z`` (the "Lite" set) and check its sha256.
"""

from __future__ import annotations

import hashlib
import sys
import urllib.request
from pathlib import Path

from .alfred import AlfredNotFound, AlfredSource

# ALFRED's own download of the trajectory JSONs (askforalfred/alfred, data/download_data.sh).
OFFICIAL_URL = "https://ai2-vision-alfred.s3-us-west-2.amazonaws.com/json_2.1.0.7z"


def locate_or_fetch(path: str | Path, url: str = OFFICIAL_URL, sha256: str | None = None) -> Path:
    path = Path(path)
    try:
        src = AlfredSource(path)
        print(f"ALFRED data: {src.path} ({src.kind})")
        return src.path
    except AlfredNotFound:
        pass
    path.mkdir(parents=True, exist_ok=True)
    target = path / "json_2.1.0.7z"
    print(f"ALFRED not found at {path}; downloading {url}", file=sys.stderr)
    try:
        with urllib.request.urlopen(url, timeout=30) as r, open(target, "wb") as fh:
            h = hashlib.sha256()
            while block := r.read(1 << 20):
                h.update(block)
                fh.write(block)
    except OSError as e:
        raise SystemExit(
            f"cannot download ALFRED ({e}). Offline? Set ALFRED_DATA to a folder holding the "
            "json_2.1.0_<split>.tar.zst archives or an unpacked data/json_2.1.0 tree."
        ) from None
    if sha256 and h.hexdigest() != sha256:
        target.unlink()
        raise SystemExit(f"checksum mismatch for {target}: got {h.hexdigest()}, expected {sha256}")
    raise SystemExit(
        f"downloaded {target} (sha256 {h.hexdigest()}); unpack it with `7z x {target} -o{path}` "
        "so that data/json_2.1.0/ lies there, then rerun."
    )


if __name__ == "__main__":
    locate_or_fetch(sys.argv[1] if len(sys.argv) > 1 else "data/alfred")
