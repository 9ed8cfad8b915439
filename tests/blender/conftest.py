"""Blender tests: real Blender as the ``bpy`` module, the extension installed from its zip.

The zip is built once per session with Blender's own ``blender_ext.py`` and installed with
``bpy.ops.extensions.package_install_files`` into a throwaway user folder; every test
then starts from a fresh factory scene (``read_homefile``, which keeps the extension).
Without bpy these tests skip, unless HYPERTEXTURE_REQUIRE_BPY=1 (CI) makes that an error.
"""
import os
import subprocess
import sys
import tempfile
from pathlib import Path

import pytest

# Blender reads this once, at import: keep the user's own preferences and extensions out.
os.environ.setdefault("BLENDER_USER_RESOURCES", tempfile.mkdtemp(prefix="ht-blender-user-"))

ROOT = Path(__file__).resolve().parents[2]

try:
    import bpy
except ImportError:  # pragma: no cover - depends on the environment
    if os.environ.get("HYPERTEXTURE_REQUIRE_BPY") == "1":
        raise
    bpy = None


def pytest_collection_modifyitems(config, items):
    here = Path(__file__).resolve().parent
    for item in items:
        if here in Path(str(item.fspath)).resolve().parents:
            item.add_marker(pytest.mark.blender)
            if bpy is None:
                item.add_marker(pytest.mark.skip(reason="bpy is not installed (pip install bpy==5.0.1)"))


def ext_tool(name):
    """Path of a tool shipped in Blender's scripts: the extension CLI or the tag list."""
    scripts = Path(bpy.utils.system_resource("SCRIPTS"))
    return {"blender_ext": scripts / "addons_core" / "bl_pkg" / "cli" / "blender_ext.py",
            "tags": scripts / "modules" / "_bpy_internal" / "extensions" / "tags.py"}[name]


def run_ext(*args):
    cmd = [sys.executable, str(ext_tool("blender_ext")), *args]
    return subprocess.run(cmd, capture_output=True, text=True, timeout=300)


@pytest.fixture(scope="session")
def ext():
    """(tool path lookup, runner) for Blender's extension command line."""
    return ext_tool, run_ext


@pytest.fixture(scope="session")
def built_zip(tmp_path_factory):
    out = tmp_path_factory.mktemp("dist")
    r = run_ext("build", "--source-dir", str(ROOT), "--output-dir", str(out), "--valid-tags", str(ext_tool("tags")))
    assert r.returncode == 0, r.stdout + r.stderr
    zips = list(out.glob("hypertexture-*.zip"))
    assert len(zips) == 1, r.stdout
    return zips[0]


@pytest.fixture(scope="session")
def installed(built_zip):
    """The extension installed from its zip and enabled; yields its Python module name."""
    res = bpy.ops.extensions.package_install_files(filepath=str(built_zip), repo="user_default",
                                                   enable_on_install=True)
    assert res == {"FINISHED"}
    name = "bl_ext.user_default.hypertexture"
    assert name in bpy.context.preferences.addons
    return name


@pytest.fixture()
def fresh(installed):
    """A fresh factory scene with the extension enabled; yields the add-on's package."""
    bpy.ops.wm.read_homefile(app_template="")
    import importlib
    pkg = importlib.import_module(installed)
    pkg.hypertexture_addon.bridge.CACHE._items.clear()
    return pkg


@pytest.fixture()
def suzanne(fresh):
    bpy.ops.object.select_all(action="DESELECT")
    bpy.ops.mesh.primitive_monkey_add(size=2.0)
    ob = bpy.context.active_object
    ob.select_set(True)
    ob.hypertexture.enabled = True
    ob.hypertexture.resolution = 40
    ht = bpy.context.scene.hypertexture
    ht.width = ht.height = 48
    return ob


# The bpy 4.2 module crashes while Python shuts down once a class with Python callbacks
# (property update/poll functions) has been registered, even after unregistering it (seen
# with a one-class script; MolecularNodes #1084 reports the same). The tests have finished
# by then, so end the process with pytest's own status before that teardown.
def pytest_sessionfinish(session, exitstatus):
    session.config._ht_status = int(exitstatus)


@pytest.hookimpl(trylast=True)
def pytest_unconfigure(config):
    if bpy is not None and bpy.app.version < (4, 3) and hasattr(config, "_ht_status"):
        sys.stdout.flush()
        sys.stderr.flush()
        os._exit(config._ht_status)
