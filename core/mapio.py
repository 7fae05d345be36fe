"""Map I/O: ROS map_server (PGM/PNG + YAML) and MovingAI ``.map`` / ``.scen``.

Malformed files raise :class:`core.errors.MapFormatError` naming the file and line.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path as FsPath

import numpy as np
import yaml

from chainscout.core.atomic import atomic_write_bytes, atomic_write_text
from chainscout.core.errors import MapFormatError
from chainscout.core.grid import FREE, OCCUPIED, UNKNOWN, OccupancyGrid

# ------------------------------------------------------------------------------------------------
# PGM (P2 ascii, P5 binary), 8 or 16 bit
# ------------------------------------------------------------------------------------------------


def _pgm_tokens(buf: bytes, path):
    """Yield (token, line, end_offset) for the header, skipping comments."""
    i, line, n = 0, 1, len(buf)
    while i < n:
        ch = buf[i : i + 1]
        if ch == b"#":
            while i < n and buf[i : i + 1] != b"\n":
                i += 1
        elif ch.isspace():
            if ch == b"\n":
                line += 1
            i += 1
        else:
            j = i
            while j < n and not buf[j : j + 1].isspace() and buf[j : j + 1] != b"#":
                j += 1
            yield buf[i:j], line, j
            i = j


def read_pgm(path) -> np.ndarray:
    """Read a PGM image (P2 or P5) into a ``(H, W)`` array, top row first."""
    path = FsPath(path)
    try:
        buf = path.read_bytes()
    except OSError as e:
        raise MapFormatError(path, None, f"cannot read image: {e.strerror or e}") from e
    toks = _pgm_tokens(buf, path)
    header = []
    end = 0
    for tok, line, tok_end in toks:
        header.append((tok, line))
        end = tok_end
        if len(header) == 4:
            break
    if len(header) < 4:
        raise MapFormatError(path, None, "truncated PGM header")
    magic = header[0][0]
    if magic not in (b"P2", b"P5"):
        raise MapFormatError(path, 1, f"not a PGM file (magic {magic[:8]!r}, expected P2 or P5)")
    try:
        w, h, maxval = (int(t) for t, _ in header[1:4])
    except ValueError as e:
        raise MapFormatError(path, header[1][1], "PGM width/height/maxval must be integers") from e
    if w <= 0 or h <= 0 or not (0 < maxval < 65536):
        raise MapFormatError(path, header[1][1], f"bad PGM size {w}x{h} or maxval {maxval}")
    if magic == b"P5":
        dtype = np.dtype(">u2") if maxval > 255 else np.dtype("u1")
        start = end + 1  # exactly one whitespace byte after maxval
        need = w * h * dtype.itemsize
        raw = buf[start : start + need]
        if len(raw) < need:
            raise MapFormatError(
                path, None, f"PGM pixel data truncated ({len(raw)} of {need} bytes)"
            )
        img = np.frombuffer(raw, dtype=dtype).reshape(h, w).astype(np.int32)
    else:
        vals = buf[end:].split()
        if len(vals) < w * h:
            raise MapFormatError(path, None, f"PGM has {len(vals)} of {w * h} pixel values")
        img = np.array([int(v) for v in vals[: w * h]], dtype=np.int32).reshape(h, w)
    if maxval != 255:
        img = np.round(img * (255.0 / maxval)).astype(np.int32)
    return img


def write_pgm(path, img: np.ndarray) -> None:
    """Write a ``(H, W)`` uint8 array as binary PGM (P5), top row first (atomically)."""
    img = np.asarray(img, dtype=np.uint8)
    h, w = img.shape
    header = f"P5\n# chainscout\n{w} {h}\n255\n".encode("ascii")
    atomic_write_bytes(path, header + img.tobytes())


# ------------------------------------------------------------------------------------------------
# ROS map_server YAML
# ------------------------------------------------------------------------------------------------

_ROS_KEYS = {"image", "resolution", "origin", "negate", "occupied_thresh", "free_thresh", "mode"}


def _read_text(path: FsPath, what: str) -> str:
    """A text file's content; unreadable or non-UTF-8 files are format errors (with the line of
    the first bad byte)."""
    try:
        data = path.read_bytes()
    except OSError as e:
        raise MapFormatError(path, None, f"cannot read {what}: {e.strerror or e}") from e
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError as e:
        line = data[: e.start].count(b"\n") + 1
        raise MapFormatError(path, line, f"not UTF-8 text (byte {data[e.start]:#04x})") from None


def _lines(text: str) -> list[str]:
    """Lines split at ``\n`` only (``\r\n`` ends too), numbered as editors number them;
    :meth:`str.splitlines` would also break at form feeds and other separators."""
    lines = [ln[:-1] if ln.endswith("\r") else ln for ln in text.split("\n")]
    return lines[:-1] if lines and lines[-1] == "" else lines


def _one_line(text: object) -> str:
    return " ".join(str(text).split())


def _short(v: object) -> str:
    """``repr`` of a value cut to one short line (a mutated file can hold anything)."""
    r = _one_line(repr(v))
    return r if len(r) <= 60 else r[:57] + "..."


def _yaml_line(text: str, key: str) -> int | None:
    for i, ln in enumerate(_lines(text), 1):
        if ln.lstrip().startswith(f"{key}:"):
            return i
    return None


def load_ros_map(yaml_path) -> OccupancyGrid:
    """Load a ROS map_server map (YAML + PGM/PNG image).

    Follows map_server: ``p = (255 - v) / 255`` (``negate: 0``) or ``v / 255`` (``negate: 1``);
    in ``trinary`` mode (default) ``p > occupied_thresh`` is occupied, ``p < free_thresh`` free and
    the rest unknown; ``scale`` keeps intermediate values as percentages; ``raw`` takes pixel values
    as they are. The image's top row becomes the grid's last row (y up).
    """
    yaml_path = FsPath(yaml_path)
    text = _read_text(yaml_path, "map YAML")
    try:
        meta = yaml.safe_load(text)
    except yaml.YAMLError as e:
        mark = getattr(e, "problem_mark", None)
        line = mark.line + 1 if mark is not None else None
        problem = getattr(e, "problem", None) or getattr(e, "reason", None) or e
        raise MapFormatError(yaml_path, line, f"invalid YAML: {_one_line(problem)}") from e
    if not isinstance(meta, dict):
        raise MapFormatError(yaml_path, None, "map YAML must be a mapping")
    for key in meta:
        if key not in _ROS_KEYS:
            raise MapFormatError(yaml_path, _yaml_line(text, str(key)), f"unknown key '{key}'")
    for key in ("image", "resolution", "origin"):
        if key not in meta:
            raise MapFormatError(yaml_path, None, f"missing required key '{key}'")

    def num(key, default=None):
        v = meta.get(key, default)
        try:
            v = float(v)
        except (TypeError, ValueError, OverflowError):
            raise MapFormatError(
                yaml_path, _yaml_line(text, key), f"'{key}' must be a number, got {_short(v)}"
            ) from None
        if not math.isfinite(v):
            raise MapFormatError(yaml_path, _yaml_line(text, key), f"'{key}' must be finite")
        return v

    res = num("resolution")
    if res <= 0:
        raise MapFormatError(yaml_path, _yaml_line(text, "resolution"), "'resolution' must be > 0")
    origin = meta["origin"]
    if not (isinstance(origin, list) and len(origin) in (2, 3)):
        raise MapFormatError(
            yaml_path, _yaml_line(text, "origin"), "'origin' must be a list [x, y, yaw]"
        )
    try:
        origin = tuple(float(v) for v in origin)
    except (TypeError, ValueError, OverflowError):
        raise MapFormatError(
            yaml_path, _yaml_line(text, "origin"), "'origin' must be numbers"
        ) from None
    if not all(math.isfinite(v) for v in origin):
        raise MapFormatError(yaml_path, _yaml_line(text, "origin"), "'origin' must be finite")
    negate = int(num("negate", 0))
    occ_t = num("occupied_thresh", 0.65)
    free_t = num("free_thresh", 0.196)
    if not (0.0 <= free_t <= occ_t <= 1.0):
        raise MapFormatError(
            yaml_path,
            _yaml_line(text, "free_thresh"),
            "need 0 <= free_thresh <= occupied_thresh <= 1",
        )
    mode = str(meta.get("mode", "trinary"))
    if mode not in ("trinary", "scale", "raw"):
        raise MapFormatError(yaml_path, _yaml_line(text, "mode"), f"unknown mode '{mode}'")

    image = meta["image"]
    if not isinstance(image, str) or not image.strip() or "\x00" in image:
        raise MapFormatError(yaml_path, _yaml_line(text, "image"), "'image' must be a file name")
    img_path = FsPath(image)
    if not img_path.is_absolute():
        img_path = yaml_path.parent / img_path
    if img_path.suffix.lower() in (".pgm", ".pnm"):
        img = read_pgm(img_path)
    else:
        try:
            from PIL import Image

            with Image.open(img_path) as im:
                img = np.asarray(im.convert("L"), dtype=np.int32)
        # Pillow reports a damaged image as OSError, SyntaxError (broken PNG), ValueError,
        # struct/zlib errors or a DecompressionBombError: every one is a bad image file
        except Exception as e:  # noqa: BLE001
            raise MapFormatError(img_path, None, f"cannot read image: {_one_line(e)}") from e
    if img.ndim != 2 or img.size == 0:
        raise MapFormatError(img_path, None, f"image has shape {img.shape}, expected a 2-D map")

    img = img[::-1]  # top row of the image is the largest y
    if mode == "raw":
        data = np.where((img >= 0) & (img <= 100), img, UNKNOWN)
    else:
        p = (img / 255.0) if negate else ((255 - img) / 255.0)
        data = np.full(img.shape, UNKNOWN, dtype=np.int16)
        data[p > occ_t] = OCCUPIED
        data[p < free_t] = FREE
        if mode == "scale":
            mid = (p >= free_t) & (p <= occ_t)
            pct = np.clip(np.round(99 * (p - free_t) / max(occ_t - free_t, 1e-9)), 1, 99)
            data[mid] = pct[mid]
    return OccupancyGrid(data.astype(np.int8), res, origin)


def save_ros_map(grid: OccupancyGrid, yaml_path, image_name: str | None = None) -> tuple[str, str]:
    """Write ``grid`` as a map_server trinary map (PGM + YAML); atomic per file.

    Returns the written ``(yaml_path, pgm_path)``. Occupied -> 0, free -> 254, unknown -> 205.
    """
    yaml_path = FsPath(yaml_path)
    pgm_name = image_name or (yaml_path.stem + ".pgm")
    pgm_path = yaml_path.parent / pgm_name
    img = np.full(grid.shape, 205, dtype=np.uint8)
    img[grid.free_mask] = 254
    img[grid.occupied_mask] = 0
    meta = {
        "image": pgm_name,
        "resolution": grid.resolution,
        "origin": [float(v) for v in grid.origin],
        "negate": 0,
        "occupied_thresh": 0.65,
        "free_thresh": 0.196,
    }
    write_pgm(pgm_path, img[::-1])
    atomic_write_text(yaml_path, yaml.safe_dump(meta, sort_keys=False))
    return str(yaml_path), str(pgm_path)


# ------------------------------------------------------------------------------------------------
# MovingAI
# ------------------------------------------------------------------------------------------------

_MOVINGAI_FREE = set(".GS")
_MOVINGAI_BLOCKED = set("@OTW")


def load_movingai_map(path, resolution: float = 1.0) -> OccupancyGrid:
    """Load a MovingAI ``.map``: grid row = file row = y, col = x; ``.G S`` free, ``@ O T W`` blocked.

    No flip: cell ``(y, x)`` of the grid is character ``x`` of map row ``y``, so ``.scen`` coordinates
    index the grid directly as ``(row, col) = (y, x)``.
    """
    path = FsPath(path)
    lines = _lines(_read_text(path, "map"))
    header: dict[str, str] = {}
    header_line: dict[str, int] = {}
    i = 0
    while i < len(lines):
        ln = lines[i].strip()
        i += 1
        if not ln:
            continue
        if ln == "map":
            break
        parts = ln.split()
        if len(parts) != 2 or parts[0] not in ("type", "height", "width"):
            raise MapFormatError(path, i, f"unexpected header line {ln[:40]!r}")
        if parts[0] in header:
            raise MapFormatError(path, i, f"repeated '{parts[0]}' header")
        header[parts[0]] = parts[1]
        header_line[parts[0]] = i
    else:
        raise MapFormatError(path, None, "missing 'map' line")
    size = {}
    for key in ("height", "width"):
        if key not in header:
            raise MapFormatError(path, None, f"missing '{key}' header")
        try:
            size[key] = int(header[key])
        except ValueError:
            size[key] = 0
        if size[key] <= 0:
            raise MapFormatError(
                path, header_line[key], f"'{key}' must be an integer > 0, got {header[key]!r}"
            )
    h, w = size["height"], size["width"]
    body = lines[i : i + h]
    if len(body) < h:
        raise MapFormatError(path, len(lines), f"expected {h} map rows, found {len(body)}")
    # rows are checked before anything is allocated: a header can claim any size
    occ = []
    for r, row in enumerate(body):
        row = row.rstrip("\r\n")
        lineno = i + r + 1
        if len(row) != w:
            raise MapFormatError(path, lineno, f"row has {len(row)} characters, expected {w}")
        chars = np.frombuffer(row.encode("latin-1", "replace"), dtype="S1")
        bad = set(row) - _MOVINGAI_FREE - _MOVINGAI_BLOCKED
        if bad:
            raise MapFormatError(path, lineno, f"unknown terrain character {sorted(bad)[0]!r}")
        occ.append(np.isin(chars, [c.encode() for c in _MOVINGAI_BLOCKED]))
    return OccupancyGrid.from_occupied(np.array(occ), resolution, (0.0, 0.0, 0.0))


@dataclass(frozen=True)
class ScenarioQuery:
    """One row of a MovingAI ``.scen`` file (cells; x = column, y = row, 0-based)."""

    bucket: int
    map_name: str
    width: int
    height: int
    start_x: int
    start_y: int
    goal_x: int
    goal_y: int
    optimal_length: float
    line: int

    @property
    def start_cell(self) -> tuple[int, int]:
        """``(row, col)``."""
        return (self.start_y, self.start_x)

    @property
    def goal_cell(self) -> tuple[int, int]:
        """``(row, col)``."""
        return (self.goal_y, self.goal_x)


_SCEN_FIELDS = (
    "bucket", "map", "width", "height", "start_x", "start_y", "goal_x", "goal_y", "optimal"
)  # fmt: skip


def load_movingai_scen(path) -> list[ScenarioQuery]:
    """Parse a MovingAI ``.scen`` file (version 1)."""
    path = FsPath(path)
    lines = _lines(_read_text(path, "scenario file"))
    out: list[ScenarioQuery] = []
    for n, ln in enumerate(lines, 1):
        if not ln.strip():
            continue
        if n == 1 and ln.strip().lower().startswith("version"):
            continue
        f = ln.split("\t")
        if len(f) != 9:
            f = ln.split()
        if len(f) != 9:
            raise MapFormatError(path, n, f"expected 9 fields, found {len(f)}")
        ints = []
        for k in (0, 2, 3, 4, 5, 6, 7):
            try:
                ints.append(int(f[k]))
            except ValueError:
                raise MapFormatError(
                    path, n, f"non-numeric field {_SCEN_FIELDS[k]!r}: {f[k]!r} (an integer)"
                ) from None
        try:
            optimal = float(f[8])
        except ValueError:
            optimal = math.nan
        if not (math.isfinite(optimal) and optimal >= 0):
            raise MapFormatError(
                path, n, f"field 'optimal' must be a finite number >= 0, got {f[8]!r}"
            )
        b, w, h, sx, sy, gx, gy = ints
        out.append(ScenarioQuery(b, f[1], w, h, sx, sy, gx, gy, optimal, n))
    return out


def load_map(path, resolution: float | None = None) -> OccupancyGrid:
    """Load a map by file type: ``.yaml``/``.yml`` (ROS map_server) or ``.map`` (MovingAI)."""
    path = FsPath(path)
    if not path.exists():
        raise MapFormatError(path, None, "no such file")
    suffix = path.suffix.lower()
    if suffix in (".yaml", ".yml"):
        return load_ros_map(path)
    if suffix == ".map":
        return load_movingai_map(path, 1.0 if resolution is None else resolution)
    raise MapFormatError(path, None, f"unknown map type '{suffix}' (expected .yaml or .map)")
