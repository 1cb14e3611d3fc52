"""Write the installable add-on zip: ``python clients/blender/build_zip.py [OUT.zip]``.

The default output is ``dist/mocap_client.zip`` at the repository's root (git ignores dist/).
"""

from __future__ import annotations

import sys
import zipfile
from pathlib import Path

HERE = Path(__file__).resolve().parent
PACKAGE = HERE / "mocap_client"
DEFAULT = HERE.parents[1] / "dist" / "mocap_client.zip"


def build(out: Path = DEFAULT) -> Path:
    """The zip of ``mocap_client/`` (its ``.py`` files under the folder ``mocap_client/``)."""
    out.parent.mkdir(parents=True, exist_ok=True)
    with zipfile.ZipFile(out, "w", zipfile.ZIP_DEFLATED) as archive:
        for path in sorted(PACKAGE.glob("*.py")):
            archive.write(path, f"mocap_client/{path.name}")
    return out


if __name__ == "__main__":
    print(build(Path(sys.argv[1]) if len(sys.argv) > 1 else DEFAULT))
