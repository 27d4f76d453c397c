"""The structure cache: VPLs and pairs(A) saved once per static shot.

The V-WSPD is view-independent, so a bake whose inputs match a saved entry
loads it instead of tracing VPLs and building pairs. An entry is named by a
content hash of exactly what the structure depends on (see `cache_key`):
the geometry, what light tracing sees of the materials, the lights, and the
VPL count, seed, epsilon and spv. Camera, resolution, frame, output path
and clamping (applied when shading) are not in it.

File format (little-endian), version FORMAT_VERSION:

    8 bytes   MAGIC
    8 bytes   header length H (uint64)
    H bytes   header: UTF-8 JSON (format, key, parts, parameters, counts,
              the array table: name, dtype, shape, offset, nbytes)
    ...       zero padding to a multiple of 64 bytes: the data section
    ...       the arrays, raw, each at a 64-byte aligned offset from the
              data section's start
    32 bytes  SHA-256 of every byte before it

The octree itself is not stored: it is rebuilt from the VPLs on load (it is
deterministic, and a tenth of the build's cost), its node numbering checked
against the saved topology hash, and every saved pair checked to be a
well-separated pair of it (`vwspd_native.Structure.from_pairs`). So no
saved index ever reaches the renderer unchecked, and a file that is
truncated, corrupted, hand-edited or from another version is refused with a
one-line reason (CacheError) and rebuilt.

Writes go to a temporary file in the cache folder, renamed into place: two
processes baking the same shot each build and write their own copy, the
last rename wins, and a reader only ever sees a complete file.
"""
from __future__ import annotations

import dataclasses
import hashlib
import json
import math
import os
import secrets
import time

import numpy as np
import vwspd_native

from .errors import InputError
from .vpl import MAX_BOUNCES, VPLSet

FORMAT_VERSION = 1
MAGIC = b"VWSPDSC\n"
SUFFIX = ".vwspd"
DIGEST_BYTES = 32
ALIGN = 64
MAX_HEADER = 1 << 20
DEFAULT_LIMIT_BYTES = 4 << 30
STALE_TEMP_SECONDS = 3600.0

VPL_ARRAYS = {"vpl_positions": ("<f8", 3), "vpl_normals": ("<f4", 3), "vpl_power": ("<f4", 3),
              "vpl_bounce": ("|u1", None)}
PAIR_ARRAYS = {"pair_offsets": "<i8", "pair_targets": "<i4"}


class CacheError(Exception):
    """A cache entry that cannot be used: the message says why in one line."""


@dataclasses.dataclass
class CacheKey:
    digest: str   # hex SHA-256 of every part: the entry's name
    parts: dict   # part name -> hex digest or value, to tell why an entry missed

    @property
    def filename(self) -> str:
        return self.digest[:40] + SUFFIX


@dataclasses.dataclass
class CachedStructure:
    vpls: VPLSet
    structure: vwspd_native.Structure | None
    build: dict          # the build's statistics when it was made
    load_seconds: float
    path: str


# ---------------------------------------------------------------- the key

def _hash_arrays(*arrays) -> str:
    h = hashlib.sha256()
    for a in arrays:
        if a is None:
            h.update(b"none")
            continue
        a = np.ascontiguousarray(a)
        h.update(f"{a.dtype.str}{a.shape}".encode())
        h.update(a.data)
    return h.hexdigest()


def _light_record(light) -> list:
    out = []
    for f in dataclasses.fields(light):
        v = getattr(light, f.name)
        if f.name == "name":
            continue  # renaming a light changes nothing it emits
        if isinstance(v, np.ndarray):
            v = v.astype(np.float64).round(12).tolist()
        elif isinstance(v, (tuple, list)):
            v = [float(x) for x in v]
        elif isinstance(v, float):
            v = float(round(v, 12))
        out.append([f.name, v])
    return out


def scene_parts(scene) -> dict:
    """Digests of what light tracing reads of a validated scene."""
    tex = [(t.pixels, np.frombuffer(f"{t.interpolation}/{t.extension}/{t.srgb}".encode(), np.uint8))
           for t in scene.textures] if scene.texture_index is not None else []
    return {
        "geometry": _hash_arrays(scene.vertices, scene.triangles, scene.corner_normals),
        "materials": _hash_arrays(scene.albedo, scene.emission, scene.uv, scene.texture_index,
                                  *[a for pair in tex for a in pair]),
        "lights": hashlib.sha256(json.dumps([_light_record(l) for l in scene.lights]).encode()).hexdigest(),
    }


def cache_key(scene, settings, parts: dict | None = None) -> CacheKey:
    """The key of the structure a bake of scene with settings needs (the
    naive method needs only the VPLs)."""
    from .structure import LEAF_SCALE

    params = {"vpls": int(settings.vpls), "seed": int(settings.seed)}
    if settings.method != "naive":
        params.update(epsilon=float(settings.epsilon), spv=int(settings.structure_spv))
    parts = dict(parts or scene_parts(scene))
    parts["params"] = params
    # What the code fixes: a change in any of these is a new entry.
    parts["algorithm"] = {"format": FORMAT_VERSION, "leaf_scale": LEAF_SCALE, "max_bounces": MAX_BOUNCES,
                          "pairs": settings.method != "naive"}
    digest = hashlib.sha256(json.dumps(parts, sort_keys=True).encode()).hexdigest()
    return CacheKey(digest, parts)


def explain_change(old: dict, new: dict) -> str:
    """Why two keys differ, for the artist: 'geometry changed', ..."""
    changed = [name for name in ("geometry", "materials", "lights") if old.get(name) != new.get(name)]
    op, np_ = old.get("params", {}), new.get("params", {})
    changed += [f"{k} changed" if k != "vpls" else "VPL count changed"
                for k in sorted(set(op) | set(np_)) if op.get(k) != np_.get(k)]
    if old.get("algorithm") != new.get("algorithm"):
        changed.append("vwspd version changed")
    names = {"geometry": "geometry changed", "materials": "materials changed", "lights": "lights changed"}
    return ", ".join(names.get(c, c) for c in changed) or "no difference found"


# ---------------------------------------------------------------- the file

def _align(n: int) -> int:
    return (n + ALIGN - 1) // ALIGN * ALIGN


def write_entry(path: str, key: CacheKey, vpls: VPLSet, structure, build: dict, shot: str = "") -> int:
    """Writes an entry atomically (temporary file + rename). Returns its size."""
    arrays = {"vpl_positions": vpls.positions, "vpl_normals": vpls.normals, "vpl_power": vpls.power,
              "vpl_bounce": vpls.bounce}
    header = {"format": FORMAT_VERSION, "key": key.digest, "parts": key.parts, "shot": shot,
              "created": time.time(), "vpl_count": len(vpls), "light_paths": int(vpls.paths),
              "build": build}
    if structure is not None:
        a = structure.pair_arrays()
        arrays.update(pair_offsets=a[0], pair_targets=a[1])
        header.update(node_count=int(structure.node_count), topology_hash=str(structure.topology_hash),
                      epsilon=float(structure.epsilon))
    dtypes = {**{k: v[0] for k, v in VPL_ARRAYS.items()}, **PAIR_ARRAYS}
    table, blobs = [], []
    offset = 0
    for name, a in arrays.items():
        a = np.ascontiguousarray(a, dtype=np.dtype(dtypes[name]))
        table.append({"name": name, "dtype": a.dtype.str, "shape": list(a.shape), "offset": offset,
                      "nbytes": int(a.nbytes)})
        blobs.append(a)
        offset = _align(offset + a.nbytes)
    header["arrays"] = table
    head = json.dumps(header, sort_keys=True).encode()
    prefix = MAGIC + len(head).to_bytes(8, "little") + head
    return _write_blobs(path, prefix, _align(len(prefix)), table, blobs)


def _write_blobs(path: str, prefix: bytes, data_start: int, table: list, blobs: list) -> int:
    folder = os.path.dirname(os.path.abspath(path))
    tmp = os.path.join(folder, f".{os.path.basename(path)}.{os.getpid()}-{secrets.token_hex(4)}.tmp")
    h = hashlib.sha256()
    try:
        with open(tmp, "xb") as f:
            def put(b):
                h.update(b)
                f.write(b)

            put(prefix + b"\0" * (data_start - len(prefix)))
            pos = data_start
            for t, a in zip(table, blobs):
                assert pos == data_start + t["offset"]
                put(memoryview(a).cast("B"))
                pos += a.nbytes
                pad = _align(pos) - pos
                put(b"\0" * pad)
                pos += pad
            f.write(h.digest())
            size = pos + DIGEST_BYTES
        os.replace(tmp, path)
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)
    return size


def read_header(path: str) -> dict:
    """The JSON header alone (no checksum: for housekeeping and explanations)."""
    with open(path, "rb") as f:
        head = f.read(len(MAGIC) + 8)
        if len(head) < len(MAGIC) + 8 or head[:len(MAGIC)] != MAGIC:
            raise CacheError("not a vwspd cache file")
        n = int.from_bytes(head[len(MAGIC):], "little")
        if n > MAX_HEADER:
            raise CacheError("its header is too long")
        try:
            return json.loads(f.read(n))
        except (ValueError, UnicodeDecodeError, RecursionError):
            raise CacheError("its header is not valid JSON") from None


def read_entry(path: str, key: CacheKey, threads: int | None = None) -> CachedStructure:
    """Loads and checks an entry; raises CacheError (one line) on anything wrong."""
    t0 = time.perf_counter()
    try:
        size = os.path.getsize(path)
        buf = np.empty(size, np.uint8)
        with open(path, "rb") as f:
            if f.readinto(memoryview(buf)) != size:
                raise CacheError("it changed size while being read")
    except OSError as e:
        raise CacheError(f"it cannot be read ({e.strerror or e})") from None
    pre = len(MAGIC) + 8
    if size < pre + DIGEST_BYTES or bytes(buf[:len(MAGIC)]) != MAGIC:
        raise CacheError("not a vwspd cache file, or truncated")
    hlen = int.from_bytes(bytes(buf[len(MAGIC):pre]), "little")
    if hlen > MAX_HEADER or pre + hlen > size - DIGEST_BYTES:
        raise CacheError("truncated (its header runs past the end)")
    try:
        header = json.loads(bytes(buf[pre:pre + hlen]))
    except (ValueError, UnicodeDecodeError, RecursionError):
        raise CacheError("its header is not valid JSON") from None
    if not isinstance(header, dict):
        raise CacheError("its header is not a JSON object")
    fmt = header.get("format")
    if fmt != FORMAT_VERSION:
        raise CacheError(f"written by another vwspd version (format {fmt!r}, this one reads {FORMAT_VERSION})")
    if header.get("key") != key.digest:
        raise CacheError("its key does not match its name")
    if hashlib.sha256(buf[:size - DIGEST_BYTES]).digest() != bytes(buf[size - DIGEST_BYTES:]):
        raise CacheError("checksum mismatch (corrupted or truncated)")
    arrays = _arrays(header, buf, _align(pre + hlen), size - DIGEST_BYTES)
    vpls = _vpls(header, arrays)
    structure = None
    if key.parts["algorithm"]["pairs"]:
        structure = _structure(header, arrays, vpls, key, threads)
    build = header.get("build") if isinstance(header.get("build"), dict) else {}
    return CachedStructure(vpls, structure, build, time.perf_counter() - t0, path)


def _arrays(header: dict, buf: np.ndarray, start: int, end: int) -> dict:
    table = header.get("arrays")
    if not isinstance(table, list):
        raise CacheError("its array table is missing")
    allowed = {**{k: v[0] for k, v in VPL_ARRAYS.items()}, **PAIR_ARRAYS}
    out = {}
    for t in table:
        try:
            name, dtype, shape = t["name"], np.dtype(t["dtype"]), tuple(int(s) for s in t["shape"])
            offset, nbytes = int(t["offset"]), int(t["nbytes"])
        except (KeyError, TypeError, ValueError, OverflowError):
            raise CacheError("its array table is malformed") from None
        if name not in allowed or dtype.str != allowed[name] or name in out:
            raise CacheError(f"unexpected array {name!r} ({dtype.str})")
        if any(s < 0 for s in shape) or len(shape) > 2 or nbytes != math.prod(shape) * dtype.itemsize:
            raise CacheError(f"array {name} has an inconsistent shape")
        offset += start
        if offset < start or offset % ALIGN or offset + nbytes > end:
            raise CacheError(f"array {name} lies outside the file")
        out[name] = buf[offset:offset + nbytes].view(dtype).reshape(shape)
    missing = set(VPL_ARRAYS) - set(out)
    if missing:
        raise CacheError(f"arrays missing: {', '.join(sorted(missing))}")
    return out


def _vpls(header: dict, a: dict) -> VPLSet:
    n = header.get("vpl_count")
    if not isinstance(n, int) or n < 1:
        raise CacheError("its VPL count is missing or not positive")
    for name, (_, cols) in VPL_ARRAYS.items():
        if a[name].shape != ((n, cols) if cols else (n,)):
            raise CacheError(f"array {name} does not hold {n} VPLs")
    pos, nrm, power = a["vpl_positions"], a["vpl_normals"], a["vpl_power"]
    if not (np.isfinite(pos).all() and np.isfinite(nrm).all() and np.isfinite(power).all()):
        raise CacheError("its VPLs contain NaN or Inf")
    if (power < 0).any() or np.abs(pos).max() > 1e30 or (np.abs(np.linalg.norm(nrm, axis=1) - 1) > 1e-3).any():
        raise CacheError("its VPLs are out of range (negative power, huge positions or non-unit normals)")
    paths = header.get("light_paths")
    if not isinstance(paths, int) or paths < 1:
        raise CacheError("its light path count is missing")
    return VPLSet(pos, nrm, power, a["vpl_bounce"], paths)


def _structure(header: dict, a: dict, vpls: VPLSet, key: CacheKey, threads):
    if "pair_offsets" not in a or "pair_targets" not in a:
        raise CacheError("its pairs are missing")
    p = key.parts["params"]
    if header.get("epsilon") != p["epsilon"]:
        raise CacheError("its epsilon does not match its key")
    try:
        s = vwspd_native.Structure.from_pairs(vpls.positions, vpls.normals, vpls.power, p["epsilon"],
                                              p["seed"], a["pair_offsets"], a["pair_targets"],
                                              threads=threads or 0)
    except ValueError as e:
        raise CacheError(f"its pairs are invalid: {e}") from None
    if s.node_count != header.get("node_count") or str(s.topology_hash) != header.get("topology_hash"):
        raise CacheError("its octree does not match the one rebuilt from its VPLs")
    return s


# ---------------------------------------------------------------- the folder

class StructureCache:
    """A folder of entries, with a size cap that removes the least recently
    used (a hit touches its entry's modification time)."""

    def __init__(self, folder: str, limit_bytes: int = DEFAULT_LIMIT_BYTES):
        if not folder:
            raise InputError("the structure cache needs a folder")
        if not (isinstance(limit_bytes, (int, float)) and limit_bytes >= 0):
            raise InputError("the cache size limit must be >= 0")
        self.folder = os.path.abspath(folder)
        self.limit_bytes = int(limit_bytes)

    def path(self, key: CacheKey) -> str:
        return os.path.join(self.folder, key.filename)

    def load(self, key: CacheKey, shot: str = "", threads: int | None = None) -> tuple[CachedStructure | None, str]:
        """(entry, '') on a hit; (None, why) on a miss or an unusable entry.
        shot names the scene being baked, to say what changed on a miss."""
        path = self.path(key)
        if not os.path.exists(path):
            return None, self._why_missing(key, shot)
        try:
            entry = read_entry(path, key, threads)
        except CacheError as e:
            return None, f"cache entry {os.path.basename(path)} ignored: {e}"
        try:
            os.utime(path)  # most recently used
        except OSError:
            pass
        return entry, ""

    def store(self, key: CacheKey, vpls: VPLSet, structure, build: dict, shot: str = "") -> str:
        """Writes an entry and applies the size cap. An entry larger than the
        cap is not kept. Returns '' or the reason nothing was kept."""
        try:
            os.makedirs(self.folder, exist_ok=True)
            path = self.path(key)
            write_entry(path, key, vpls, structure, build, shot)
        except OSError as e:
            return f"the structure was not cached: {self.folder} is not writable ({e.strerror or e})"
        self.enforce_limit(keep=path)
        return "" if os.path.exists(path) else "the structure is larger than the cache limit: not cached"

    def entries(self) -> list[tuple[float, int, str]]:
        """(modification time, size, path) of every entry, oldest first."""
        out = []
        try:
            it = list(os.scandir(self.folder))
        except OSError:
            return out
        for e in it:
            if e.name.endswith(SUFFIX) and not e.name.startswith("."):
                try:
                    st = e.stat()
                except OSError:
                    continue
                out.append((st.st_mtime, st.st_size, e.path))
        return sorted(out)

    def size(self) -> tuple[int, int]:
        """(bytes, entries) in the folder."""
        e = self.entries()
        return sum(s for _, s, _ in e), len(e)

    def enforce_limit(self, keep: str | None = None) -> None:
        entries = self.entries()
        total = sum(s for _, s, _ in entries)
        for mtime, size, path in entries:  # oldest first
            if total <= self.limit_bytes:
                break
            if path == keep and total - size <= self.limit_bytes and size <= self.limit_bytes:
                continue
            _remove(path)
            total -= size
        self._remove_stale_temporaries()

    def clear(self) -> int:
        """Removes every entry (and stale temporary files); returns the bytes freed."""
        freed = 0
        for _, size, path in self.entries():
            if _remove(path):
                freed += size
        self._remove_stale_temporaries(age=0.0)
        return freed

    def _remove_stale_temporaries(self, age: float = STALE_TEMP_SECONDS) -> None:
        # Left by a process killed while writing; a live writer's file is young.
        try:
            it = list(os.scandir(self.folder))
        except OSError:
            return
        now = time.time()
        for e in it:
            if e.name.startswith(".") and e.name.endswith(".tmp") and SUFFIX in e.name:
                try:
                    if now - e.stat().st_mtime > age:
                        _remove(e.path)
                except OSError:
                    pass

    def _why_missing(self, key: CacheKey, shot: str) -> str:
        """Why no entry: the newest entry of the same shot tells what changed."""
        newest = None
        for mtime, _, path in reversed(self.entries()):
            try:
                h = read_header(path)
            except (CacheError, OSError):
                continue
            if isinstance(h, dict) and isinstance(h.get("parts"), dict) and h.get("shot") == shot:
                newest = h
                break
        if newest is None:
            return "no cached structure for this shot yet"
        return explain_change(newest["parts"], key.parts)


def _remove(path: str) -> bool:
    try:
        os.unlink(path)
        return True
    except OSError:
        return False
