"""``blender --background FILE --python-exit-code N --python-expr EXPR`` with pip's bpy module,
for running the farm's .blend job template here (tests/blender/test_farm_blend.py): opens FILE
as Blender would (a missing file leaves the startup scene, as Blender does), with the
Hypertexture extension enabled from this repository, then runs EXPR."""
import importlib.util
import os
import sys
from pathlib import Path

import bpy

ROOT = Path(__file__).resolve().parents[2]


def main(argv):
    blend = argv[argv.index("--background") + 1]
    code = argv[argv.index("--python-expr") + 1]
    spec = importlib.util.spec_from_file_location("pawn_fire", ROOT / "examples" / "pawn_fire.py")
    example = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(example)
    example.enable_hypertexture()
    if os.path.exists(blend):
        bpy.ops.wm.open_mainfile(filepath=blend)
    else:
        print(f"Error: Cannot read file \"{blend}\": No such file or directory")
    try:
        exec(compile(code, "<python-expr>", "exec"), {"__name__": "__main__"})
    except SystemExit as e:
        return int(e.code or 0)
    return 0


if __name__ == "__main__":
    status = main(sys.argv)
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(status)  # the bpy 4.2 module can crash in Python's shutdown after an add-on ran
