"""Make the project's own packages win over the test folders of the same name.

``tests/`` is on ``sys.path`` (the root conftest has no package), so ``tests/tracker``
would be imported as a namespace package ``tracker`` unless the project root (where the
real ``tracker`` package lives) is on ``sys.path`` too: a regular package found anywhere
on the path beats a namespace portion.
"""

from __future__ import annotations

import sys
from pathlib import Path

_ROOT = str(Path(__file__).resolve().parents[2])
if _ROOT not in sys.path:
    sys.path.append(_ROOT)
for _name in [m for m in sys.modules if m == "tracker" or m.startswith("tracker.")]:
    if getattr(sys.modules[_name], "__file__", None) is None:  # a namespace stand-in
        del sys.modules[_name]
