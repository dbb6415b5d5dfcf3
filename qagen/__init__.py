"""qagen: question-answering and summarization corpora from recorded robot episodes (ALFRED).

``qagen.build``, ``qagen.generate`` and ``qagen.validate`` are the library's entry points
(the functions; their modules are ``sys.modules["qagen.build"]`` and so on). They are
imported here, once, so that the names stay the functions whatever is imported later.
"""

from __future__ import annotations

__version__ = "1.0.0"

from .build import build  # noqa: E402
from .generate import generate  # noqa: E402
from .validate import validate  # noqa: E402

__all__ = ["__version__", "build", "generate", "validate"]
