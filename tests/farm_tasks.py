"""A frame task that kills its worker the first time (tests/test_farm.py): sent to the
workers by value, so they need not import the tests."""
import os

from core import farm
from core.description.animation import frame_path
from core.field.io import temp_prefix


def dies_once(scene, frame, out, view="standard"):
    """The first attempt at the first frame leaves a half-written temporary file and ends its
    process, as a machine that fails mid-frame would; every other attempt is ``frame_task``."""
    marker = os.path.join(os.path.dirname(os.path.abspath(out)), ".died")
    if frame == 1 and not os.path.exists(marker):
        open(marker, "w").close()
        path = frame_path(out, frame)
        with open(os.path.join(os.path.dirname(os.path.abspath(path)), temp_prefix(path) + "half"), "wb") as fh:
            fh.write(b"\x89PNG half a frame")
        os._exit(1)
    return farm.frame_task(scene, frame, out, view)
