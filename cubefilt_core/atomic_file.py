"""Writing a file so that it appears only when complete: a temporary file beside it, then a rename.

A reader (Blender loading a result, a render farm reading a frame) never sees
half a file, and a failure leaves nothing behind and the old file, if any, as
it was. `os.replace` is atomic on POSIX and Windows within one folder.
"""

from __future__ import annotations

import os
import tempfile
from collections.abc import Callable

__all__ = ["write_atomically"]


def write_atomically(path: str | os.PathLike, write: Callable[[str], None], *, make_folder: bool = False) -> None:
    """Call ``write(temp)`` to fill a temporary file beside `path`, then rename it to `path`.

    `make_folder`: create `path`'s folder first (else it must exist). The
    file gets the permissions of a normal new file (the umask's), not
    `tempfile`'s 0600. Any exception from `write` removes the temporary file
    and propagates.
    """
    path = os.fspath(path)
    folder = os.path.dirname(os.path.abspath(path))
    if make_folder:
        os.makedirs(folder, exist_ok=True)
    fd, temp = tempfile.mkstemp(suffix=os.path.splitext(path)[1] + ".part", dir=folder)
    os.close(fd)
    try:
        write(temp)
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(temp, 0o666 & ~umask)
        os.replace(temp, path)
    except BaseException:
        if os.path.exists(temp):
            os.remove(temp)
        raise
