"""Reading and writing volumes: raw voxel files and NRRD (attached or detached headers).

Volumes come back as a ``Grid`` in (z, y, x) order with the file's spacing. Files are
written to a temporary name and renamed, so a failed write never leaves half a file.
"""
from __future__ import annotations

import gzip
import os
import tempfile

import numpy as np

from .grid import Grid, as_spacing
from .mesh.triangles import triangulate

_NRRD_TYPES = {
    "int8": "i1", "signed char": "i1", "int8_t": "i1",
    "uint8": "u1", "uchar": "u1", "unsigned char": "u1", "uint8_t": "u1",
    "int16": "i2", "short": "i2", "short int": "i2", "signed short": "i2", "int16_t": "i2",
    "uint16": "u2", "ushort": "u2", "unsigned short": "u2", "uint16_t": "u2",
    "int32": "i4", "int": "i4", "signed int": "i4", "int32_t": "i4",
    "uint32": "u4", "uint": "u4", "unsigned int": "u4", "uint32_t": "u4",
    "int64": "i8", "longlong": "i8", "long long": "i8", "int64_t": "i8",
    "uint64": "u8", "ulonglong": "u8", "unsigned long long": "u8", "uint64_t": "u8",
    "float": "f4", "double": "f8",
}


def _gunzip_or_raw(data, path):
    if data[:2] == b"\x1f\x8b":
        try:
            return gzip.decompress(data)
        except (OSError, EOFError) as e:
            raise ValueError(f"{path}: gzip data is truncated or corrupt ({e})") from None
    return data


def _to_array(data, shape, dtype, path):
    expected = int(np.prod(shape)) * dtype.itemsize
    if len(data) != expected:
        shape_xyz = " x ".join(str(s) for s in shape[::-1])
        raise ValueError(
            f"{path}: expected {expected} bytes for {shape_xyz} voxels (x, y, z) of {dtype.name}, "
            f"found {len(data)}" + (" (file is truncated)" if len(data) < expected else ""))
    a = np.frombuffer(data, dtype=dtype).reshape(shape)
    return a.astype(dtype.newbyteorder("="), copy=True)


def read_raw(path, shape, dtype="uint8", byte_order="little", spacing=(1, 1, 1), origin=(0, 0, 0),
             offset=0):
    """Read a raw voxel file (optionally gzipped) stored z, y, x with x fastest.

    ``shape`` and ``spacing`` are in (z, y, x) order; ``byte_order`` is "little" or "big".
    """
    shape = tuple(int(s) for s in shape)
    if len(shape) != 3 or min(shape) < 1:
        raise ValueError(f"shape must be 3 positive sizes (z, y, x), got {shape}")
    if byte_order not in ("little", "big"):
        raise ValueError(f"byte_order must be 'little' or 'big', got {byte_order!r}")
    dt = np.dtype(dtype).newbyteorder("<" if byte_order == "little" else ">")
    with open(path, "rb") as fh:
        data = _gunzip_or_raw(fh.read(), path)
    return Grid(_to_array(data[int(offset):], shape, dt, path), as_spacing(spacing), origin)


def _parse_vector(text):
    return [float(v) for v in text.strip().strip("()").split(",")]


def read_nrrd_header(path):
    """Parse an NRRD header. Returns (fields dict, bytes after the header or None if detached)."""
    with open(path, "rb") as fh:
        blob = fh.read()
    if not blob.startswith(b"NRRD"):
        raise ValueError(f"{path}: not an NRRD file (missing 'NRRD000X' magic line)")
    fields, pos = {}, None
    lines = blob.split(b"\n")
    offset = 0
    for i, raw in enumerate(lines):
        offset += len(raw) + 1
        line = raw.decode("latin-1").rstrip("\r")
        if i == 0 or line.startswith("#"):
            continue
        if line == "":
            pos = offset
            break
        if ":=" in line:
            continue  # key/value pairs carry no geometry
        key, sep, value = line.partition(":")
        if not sep:
            raise ValueError(f"{path}: malformed header line {i + 1}: {line!r}")
        fields[key.strip().lower()] = value.strip()
    payload = blob[pos:] if pos is not None and pos <= len(blob) else b""
    return fields, payload


def read_nrrd(path):
    """Read a 3-D NRRD volume (raw, gzip or text encoding; attached or detached data)."""
    fields, payload = read_nrrd_header(path)
    for key in ("type", "dimension", "sizes", "encoding"):
        if key not in fields:
            raise ValueError(f"{path}: NRRD header lacks the required field '{key}'")
    if int(fields["dimension"]) != 3:
        raise ValueError(f"{path}: only 3-D NRRD volumes are supported, dimension is {fields['dimension']}")
    t = fields["type"].lower()
    if t not in _NRRD_TYPES:
        raise ValueError(f"{path}: unsupported NRRD type {fields['type']!r}")
    dt = np.dtype(_NRRD_TYPES[t])
    endian = fields.get("endian", "little").lower()
    dt = dt.newbyteorder("<" if endian == "little" else ">")
    sx, sy, sz = (int(s) for s in fields["sizes"].split())
    shape = (sz, sy, sx)
    spacing_xyz = [1.0, 1.0, 1.0]
    origin_xyz = [0.0, 0.0, 0.0]
    if "spacings" in fields:
        spacing_xyz = [float(s) if s.lower() != "nan" else 1.0 for s in fields["spacings"].split()]
    elif "space directions" in fields:
        vecs = [v for v in fields["space directions"].replace(") (", ")|(").split("|")]
        spacing_xyz = [float(np.linalg.norm(_parse_vector(v))) for v in vecs]
    if "space origin" in fields:
        origin_xyz = _parse_vector(fields["space origin"])
    if "data file" in fields or "datafile" in fields:
        name = fields.get("data file", fields.get("datafile"))
        if name.split()[0].upper() == "LIST" or "%" in name:
            raise ValueError(f"{path}: multi-file NRRD data ('{name}') is not supported")
        data_path = name if os.path.isabs(name) else os.path.join(os.path.dirname(os.path.abspath(path)), name)
        if not os.path.exists(data_path):
            raise ValueError(f"{path}: detached data file not found: {data_path}")
        with open(data_path, "rb") as fh:
            payload = fh.read()
        src = data_path
    else:
        src = path
    enc = fields["encoding"].lower()
    skip = int(fields.get("byte skip", "0"))
    if enc in ("gzip", "gz"):
        try:
            payload = gzip.decompress(payload)
        except (OSError, EOFError) as e:
            raise ValueError(f"{src}: gzip data is truncated or corrupt ({e})") from None
    elif enc in ("text", "txt", "ascii"):
        vals = np.array(payload.split(), dtype=np.float64)
        n = sx * sy * sz
        if vals.size != n:
            raise ValueError(f"{src}: expected {n} text values, found {vals.size}")
        values = vals.astype(dt.newbyteorder("=")).reshape(shape)
        return Grid(values, as_spacing(spacing_xyz[::-1]), origin_xyz[::-1])
    elif enc != "raw":
        raise ValueError(f"{src}: unsupported NRRD encoding {fields['encoding']!r} (raw, gzip, text)")
    if skip == -1:
        payload = payload[len(payload) - sx * sy * sz * dt.itemsize:]
    elif skip:
        payload = payload[skip:]
    values = _to_array(payload, shape, dt, src)
    return Grid(values, as_spacing(spacing_xyz[::-1]), origin_xyz[::-1])


def temp_prefix(path):
    """The name a temporary file written for ``path`` starts with: ``.<name>.tmp-``."""
    return f".{os.path.basename(path)}.tmp-"


def _temp_beside(path, what):
    """A new temporary file in ``path``'s folder: (fd, name); ValueError naming ``path``."""
    folder = os.path.dirname(os.path.abspath(path))
    if not os.path.isdir(folder):
        raise ValueError(f"{what} {path}: the folder {folder} does not exist")
    try:  # named after the file, so a run that died writing it is known by its leftovers
        return tempfile.mkstemp(prefix=temp_prefix(path), dir=folder)
    except OSError as e:
        raise ValueError(f"{what} {path}: cannot write in {folder} ({e.strerror})") from None


def new_file_mode():
    """The mode a new file gets (0o666 less the umask), read without changing the umask
    where the system tells it (Linux), since setting it is process-wide."""
    try:
        with open("/proc/self/status") as fh:
            for line in fh:
                if line.startswith("Umask:"):
                    return 0o666 & ~int(line.split()[1], 8)
    except (OSError, ValueError):
        pass
    umask = os.umask(0o022)
    os.umask(umask)
    return 0o666 & ~umask


def check_writable(path, what="output"):
    """Refuse, before any work, an output whose folder cannot take a new file (a trial
    file is made there and removed, which also catches what permission bits do not say)."""
    fd, tmp = _temp_beside(path, what)
    os.close(fd)
    os.unlink(tmp)


def atomic_write(path, data: bytes):
    """Write bytes to ``path`` through a temporary file in the same folder, then rename."""
    fd, tmp = _temp_beside(path, "output")
    try:
        with os.fdopen(fd, "wb") as fh:
            fh.write(data)
        # mkstemp makes the file private; give it the mode a plain open() would have.
        os.chmod(tmp, os.stat(path).st_mode & 0o7777 if os.path.exists(path) else new_file_mode())
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


def write_nrrd(path, grid, encoding="gzip"):
    """Write a Grid as a single-file NRRD (raw or gzip), spacing and origin included."""
    if encoding not in ("raw", "gzip"):
        raise ValueError(f"encoding must be 'raw' or 'gzip', got {encoding!r}")
    v = np.ascontiguousarray(grid.values)
    inv = {"i1": "int8", "u1": "uint8", "i2": "int16", "u2": "uint16", "i4": "int32", "u4": "uint32",
           "i8": "int64", "u8": "uint64", "f4": "float", "f8": "double"}
    kind = v.dtype.kind + str(v.dtype.itemsize)
    if v.dtype == np.bool_:
        v, kind = v.astype(np.uint8), "u1"
    if kind not in inv:
        raise ValueError(f"cannot write dtype {v.dtype} to NRRD")
    sp = grid.spacing[::-1]
    org = grid.origin[::-1]
    head = ["NRRD0004", f"type: {inv[kind]}", "dimension: 3",
            "sizes: " + " ".join(str(s) for s in v.shape[::-1]),
            "space dimension: 3",
            "space directions: " + " ".join(
                "(" + ",".join(repr(float(sp[i]) if j == i else 0.0) for j in range(3)) + ")" for i in range(3)),
            "space origin: (" + ",".join(repr(float(o)) for o in org) + ")",
            "endian: little", f"encoding: {encoding}"]
    data = v.astype(v.dtype.newbyteorder("<")).tobytes()
    if encoding == "gzip":
        data = gzip.compress(data, compresslevel=6)
    atomic_write(path, ("\n".join(head) + "\n\n").encode("ascii") + data)


NRRD_EXTENSIONS = (".nrrd", ".nhdr")
NRRD = "NRRD (" + "/".join(NRRD_EXTENSIONS) + ")"
RAW_DTYPES = ("uint8", "int8", "uint16", "int16", "float32")  # raw volumes a user interface offers


def is_nrrd(path):
    return str(path).lower().endswith(NRRD_EXTENSIONS)


def read_volume(path, **raw_options):
    """Read an NRRD (.nrrd/.nhdr) file, or a raw file when ``raw_options`` give its shape."""
    if not os.path.exists(path):
        raise ValueError(f"volume file {path} does not exist")
    if is_nrrd(path):
        return read_nrrd(path)
    if "shape" not in raw_options:
        raise ValueError(f"{path}: a raw volume needs shape=(z, y, x) (and dtype, byte_order, spacing)")
    return read_raw(path, **raw_options)


# ------------------------------------------------------------------------ meshes

def _read_obj(path):
    verts, faces = [], []
    with open(path, "r", encoding="utf-8", errors="replace") as fh:
        for ln, line in enumerate(fh, 1):
            if line.startswith("v "):
                parts = line.split()
                if len(parts) < 4:
                    raise ValueError(f"{path}:{ln}: vertex needs 3 coordinates: {line.strip()!r}")
                verts.append([float(x) for x in parts[1:4]])
            elif line.startswith("f "):
                idx = []
                for tok in line.split()[1:]:
                    i = int(tok.split("/")[0])
                    idx.append(i - 1 if i > 0 else len(verts) + i)  # OBJ is 1-based; negative = relative
                faces.append(idx)
    return np.array(verts, dtype=np.float64).reshape(-1, 3), faces


def _read_off(path):
    with open(path, "r", encoding="utf-8", errors="replace") as fh:
        tokens = [ln.split("#")[0].split() for ln in fh]
    tokens = [t for t in tokens if t]
    head = tokens[0]
    if not head[0].endswith("OFF"):
        raise ValueError(f"{path}: not an OFF file (first keyword {head[0]!r})")
    rest = head[1:] if len(head) > 1 else []
    counts = rest if rest else tokens[1]
    body = tokens[1:] if rest else tokens[2:]
    nv, nf = int(counts[0]), int(counts[1])
    if len(body) < nv + nf:
        raise ValueError(f"{path}: expected {nv} vertices and {nf} faces, found {len(body)} lines")
    verts = np.array([[float(x) for x in body[i][:3]] for i in range(nv)], dtype=np.float64)
    faces = []
    for i in range(nv, nv + nf):
        k = int(body[i][0])
        faces.append([int(x) for x in body[i][1:1 + k]])
    return verts, faces


def _read_stl(path):
    data = open(path, "rb").read()
    if len(data) >= 84:
        n = int(np.frombuffer(data, dtype="<u4", count=1, offset=80)[0])
        if len(data) == 84 + 50 * n:  # binary
            rec = np.frombuffer(data, dtype=np.dtype([("n", "<f4", 3), ("v", "<f4", (3, 3)), ("a", "<u2")]),
                                count=n, offset=84)
            v = rec["v"].reshape(-1, 3).astype(np.float64)
            return v, np.arange(v.shape[0]).reshape(-1, 3)
    text = data.decode("ascii", errors="replace")
    vals = [ln.split()[1:4] for ln in text.splitlines() if ln.strip().startswith("vertex")]
    if not vals or len(vals) % 3:
        raise ValueError(f"{path}: not a readable STL (binary size mismatch, no ASCII facets)")
    v = np.array(vals, dtype=np.float64)
    return v, np.arange(v.shape[0]).reshape(-1, 3)


UP_AXES = ("y", "z")
MESH_READERS = {".obj": _read_obj, ".off": _read_off, ".stl": _read_stl}  # other formats: trimesh
MESH_FORMATS = ", ".join(e[1:].upper() for e in MESH_READERS) + ", PLY"  # PLY and the rest via trimesh


def y_up_to_z_up(v):
    """Blender's OBJ import (forward -Z, up Y): a file's (x, y, z) is Blender's (x, -z, y)."""
    return np.stack([v[:, 0], -v[:, 2], v[:, 1]], axis=1)


def read_mesh(path, up=None):
    """Read a triangle mesh: OBJ, OFF and STL natively, PLY (and others) through trimesh.

    Returns (vertices (n, 3) float64, faces (m, 3) int64); polygons are fan-triangulated.
    ``up``: the file's up axis. OBJ files are Y-up (the default "y" turns them Z-up as
    Blender's importer does, so a file renders the same way up here as in Blender); other
    formats are read as they are, as Blender reads them ("z"). ``up="z"`` keeps an OBJ as it is.
    """
    low = str(path).lower()
    up = (up or ("y" if low.endswith(".obj") else "z")).lower()
    if up not in UP_AXES:
        raise ValueError(f"up must be one of {UP_AXES} (the file's up axis), got {up!r}")
    reader = MESH_READERS.get(os.path.splitext(low)[1])
    if reader is not None:
        v, f = reader(path)
    else:
        try:
            import trimesh  # optional: only for formats without a reader here
        except ImportError:
            raise ValueError(f"{path}: reading this format needs the 'trimesh' package "
                             f"(pip install trimesh); {', '.join(e[1:].upper() for e in MESH_READERS)} need nothing") from None
        m = trimesh.load(path, force="mesh", process=False)
        v, f = np.asarray(m.vertices, dtype=np.float64), np.asarray(m.faces, dtype=np.int64)
    if up == "y" and len(v):
        v = y_up_to_z_up(v)
    if len(v) == 0 or len(f) == 0:
        raise ValueError(f"{path}: the mesh has no vertices or no faces")
    return v, triangulate(f)


def mesh_arrays(spec, what):
    """(vertices, faces) of a mesh given as ``{"path": FILE}`` or inline ``vertices``/``faces``."""
    if spec.get("path"):
        return read_mesh(spec["path"], spec.get("up"))
    if spec.get("vertices") is None or spec.get("faces") is None:
        raise ValueError(f"{what}: a mesh needs a 'path' ({MESH_FORMATS}) or 'vertices' and 'faces'")
    return np.asarray(spec["vertices"], dtype=np.float64), np.asarray(spec["faces"])
