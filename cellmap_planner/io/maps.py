"""
Map files: Nav2 map_server YAML maps, cost grids and MovingAI ``.map`` files.

Everything here is ROS-free (numpy, PyYAML, Pillow).  A loaded map is a
:class:`GridMap` holding exactly the ``nav_msgs/OccupancyGrid`` data that
Nav2's ``map_server`` would publish for the same file: int8 values 0..100 and
-1 for unknown, row 0 = the LOWEST y (the image flipped vertically, as
``map_server`` does), so ``occupancy[row, col]`` is ``data[row * width + col]``.

The image conversion replicates ``nav2_map_server/src/map_io.cpp``
(``loadMapFromFile``) rule by rule:

* ``shade`` = mean of the R, G, B channels on a 0..1 scale; in ``trinary``
  mode an image with an alpha channel also averages in the alpha value
  (opaque = 1), as map_server does "to preserve existing behavior".
* ``occ`` = ``shade`` if ``negate`` else ``1 - shade``.
* ``trinary``: 100 if ``occupied_thresh < occ``, 0 if ``occ < free_thresh``,
  else -1.
* ``scale``: -1 for a pixel that is not fully opaque, then as ``trinary``
  but the values in between become ``rint((occ - free_thresh) /
  (occupied_thresh - free_thresh) * 100)``.
* ``raw``: ``round(shade * 255)`` when it lies in 0..100, else -1
  (``negate`` is ignored, as in map_server).

Pixel values are handled as GraphicsMagick 16-bit quanta (an 8-bit value
``v`` is ``257 * v``), the build Nav2 uses on Ubuntu.  Two limits come from
Pillow: a PGM whose maxval is neither 255 nor 65535 is rescaled to 8 bits by
Pillow, and 16-bit colour PNGs are reduced to 8 bits per channel; 8-bit
images and 16-bit grey images are read exactly.

MovingAI maps (https://movingai.com/benchmarks/formats.html) have their
first text row at the TOP.  :func:`load_movingai` keeps map_server's y-up
convention: file row ``r`` becomes grid row ``H - 1 - r``, so a picture drawn
with row 0 at the bottom looks like the file as a human reads it, and the
MovingAI point ``(x, y)`` is the cell ``(H - 1 - y, x)``
(:func:`movingai_to_cell`).
"""

from dataclasses import dataclass, field
import math
import numbers
import os

import numpy as np
from PIL import Image, UnidentifiedImageError
import yaml

from ..conventions import (DEFAULT_OCCUPIED_THRESHOLD, OCCUPANCY_FREE, OCCUPANCY_OCCUPIED,
                           OCCUPANCY_UNKNOWN)
# MapFileError lives in cellmap_planner.errors; importable from here as before.
from ..errors import InvalidGrid, InvalidParameter, MapFileError
from ..geometry import GridGeometry
from ..grid_values import occupancy_to_free

__all__ = [
    'GridMap', 'MOVINGAI_BLOCKED', 'MOVINGAI_PASSABLE', 'MapFileError', 'MapYaml',
    'cell_to_movingai',
    'load_cost', 'load_map', 'load_movingai', 'movingai_to_cell', 'read_map_yaml', 'save_map',
]

#: MovingAI terrain characters a path may use, and those it may not.
MOVINGAI_PASSABLE = frozenset('.GS')
MOVINGAI_BLOCKED = frozenset('@OTW')

_MODES = ('trinary', 'scale', 'raw')
# Occupancy of each ASCII character of a MovingAI map row; -1 marks an unknown character.
_MOVINGAI_TABLE = np.full(256, -1, dtype=np.int8)
_MOVINGAI_TABLE[[ord(ch) for ch in MOVINGAI_PASSABLE]] = OCCUPANCY_FREE
_MOVINGAI_TABLE[[ord(ch) for ch in MOVINGAI_BLOCKED]] = OCCUPANCY_OCCUPIED
# GraphicsMagick's MaxRGB for a 16-bit quantum build.
_MAX_Q = 65535.0


@dataclass(frozen=True, eq=False)
class GridMap:
    """
    An occupancy grid as ``map_server`` publishes it.

    Attributes
    ----------
    occupancy : ndarray of int8, shape (H, W)
        0..100 (occupancy probability in percent) or -1 (unknown); row 0 is
        the lowest y, column 0 the lowest x.  Read-only.
    resolution : float
        Side of a cell [m].
    origin : tuple of float
        ``(x [m], y [m], yaw [rad])``: the pose of the outer corner of cell
        ``(0, 0)`` in ``frame_id``.
    frame_id : str
        Frame of the map.
    geometry : GridGeometry
        Where the map lies (derived from the above): cell <-> world.

    """

    occupancy: np.ndarray
    resolution: float
    origin: tuple
    frame_id: str = 'map'
    geometry: GridGeometry = field(init=False, repr=False)

    def __post_init__(self):
        occ = np.asarray(self.occupancy)
        if occ.ndim != 2 or occ.shape[0] < 1 or occ.shape[1] < 1:
            raise InvalidGrid(f'occupancy: expected a 2-D array (H, W), got shape {occ.shape}')
        if not np.issubdtype(occ.dtype, np.integer):
            raise InvalidGrid(f'occupancy: expected integers, got dtype {occ.dtype}')
        bad = (occ < OCCUPANCY_UNKNOWN) | (occ > OCCUPANCY_OCCUPIED)
        if bad.any():
            r, c = np.argwhere(bad)[0]
            raise InvalidGrid(f'occupancy: values must be -1 or 0..100; cell ({r}, {c}) '
                              f'holds {occ[r, c]}')
        occ = np.array(occ, dtype=np.int8, copy=True)
        occ.setflags(write=False)
        object.__setattr__(self, 'occupancy', occ)
        res = _finite_number(self.resolution)
        if res is None or res <= 0:
            raise InvalidGrid(f'resolution: expected a positive number [m], got '
                              f'{self.resolution!r}')
        object.__setattr__(self, 'resolution', res)
        origin = tuple(self.origin) if _is_sequence(self.origin) else ()
        values = tuple(_finite_number(v) for v in origin)
        if len(values) != 3 or None in values:
            raise InvalidGrid(f'origin: expected three finite numbers (x, y, yaw), got '
                              f'{self.origin!r}')
        object.__setattr__(self, 'origin', values)
        if not isinstance(self.frame_id, str):
            raise InvalidGrid(f'frame_id: expected a string, got {self.frame_id!r}')
        # The origin's yaw as given (not normalised), as this class always used it.
        object.__setattr__(self, 'geometry', GridGeometry(
            occ.shape[1], occ.shape[0], res, values[0], values[1], values[2], self.frame_id))

    @property
    def shape(self):
        """Return ``(H, W)``."""
        return self.occupancy.shape

    @property
    def height(self):
        """Return the number of rows H."""
        return self.occupancy.shape[0]

    @property
    def width(self):
        """Return the number of columns W."""
        return self.occupancy.shape[1]

    def free(self, occupied_threshold=DEFAULT_OCCUPIED_THRESHOLD, allow_unknown=False):
        """
        Return the cells a path may use, a bool array (H, W).

        :func:`cellmap_planner.grid_values.occupancy_to_free`: a known cell
        is free when ``0 <= value < occupied_threshold`` (any finite number;
        Nav2's default ``occupied_thresh`` 0.65 is 65 here); an unknown cell
        (-1) is free only with ``allow_unknown``.
        """
        return occupancy_to_free(self.occupancy, occupied_threshold, allow_unknown)

    def cell_to_world(self, row, col):
        """
        Return the world ``(x, y)`` [m] of the centre of cell ``(row, col)``.

        The origin's yaw rotates the grid about its origin corner, as in a
        ``nav_msgs/OccupancyGrid`` (:meth:`GridGeometry.cell_centre`).
        """
        return self.geometry.cell_centre(row, col)

    def world_to_cell(self, x, y):
        """
        Return the cell ``(row, col)`` containing the world point ``(x, y)`` [m].

        The cell may lie outside the grid (callers check); a non-finite
        point raises ``ValueError`` (:meth:`GridGeometry.cell_of`).
        """
        return self.geometry.cell_of(x, y)

    def contains(self, row, col):
        """Return True when ``(row, col)`` lies inside the grid."""
        return self.geometry.contains(row, col)


# --------------------------------------------------------------------------- helpers

def _is_sequence(value):
    return isinstance(value, (list, tuple, np.ndarray))


def _finite_number(value):
    """Return ``value`` as a finite float, or None when it is not a finite real number."""
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, numbers.Real):
        return None
    value = float(value)
    return value if math.isfinite(value) else None


def _read_yaml(path):
    try:
        with open(path, 'r', encoding='utf-8') as stream:
            doc = yaml.safe_load(stream)
    except FileNotFoundError:
        raise MapFileError(path, None, 'file not found') from None
    except (OSError, UnicodeDecodeError) as exc:
        raise MapFileError(path, None, f'cannot read the file ({exc})') from None
    except yaml.YAMLError as exc:
        mark = getattr(exc, 'problem_mark', None)
        where = f' at line {mark.line + 1}, column {mark.column + 1}' if mark else ''
        raise MapFileError(path, None, f'not valid YAML{where}') from None
    if not isinstance(doc, dict):
        raise MapFileError(path, None, 'expected a YAML mapping of map fields (image, '
                           f'resolution, origin, ...), got {type(doc).__name__}')
    return doc


def _required(doc, path, key):
    if key not in doc or doc[key] is None:
        raise MapFileError(path, key, 'missing (map_server requires it)')
    return doc[key]


def _number_field(doc, path, key):
    value = _required(doc, path, key)
    number = _finite_number(value)
    if number is None:
        raise MapFileError(path, key, f'expected a finite number, got {value!r}')
    return number


@dataclass(frozen=True)
class MapYaml:
    """The fields of a map_server YAML file, checked; ``image`` is an absolute path."""

    path: str
    image: str
    resolution: float
    origin: tuple
    negate: bool
    occupied_thresh: float
    free_thresh: float
    mode: str


def read_map_yaml(yaml_path):
    """
    Read and check the fields of a map_server YAML file.

    Follows ``loadMapYaml``: ``image``, ``resolution``, ``origin`` (3 numbers),
    ``occupied_thresh``, ``free_thresh`` and ``negate`` (an integer or a
    boolean) are required, ``mode`` defaults to ``trinary`` (any case).
    A relative ``image`` is relative to the YAML file's folder.  Beyond
    map_server, ``resolution`` must be positive and, in ``scale`` mode,
    ``free_thresh < occupied_thresh`` (its formula divides by the difference).

    Returns
    -------
    MapYaml

    Raises
    ------
    MapFileError
        Naming the file and the field at fault.

    """
    path = os.fspath(yaml_path)
    doc = _read_yaml(path)
    image = _required(doc, path, 'image')
    if not isinstance(image, str) or not image.strip():
        raise MapFileError(path, 'image', f'expected a non-empty file name, got {image!r}')
    image = os.path.join(os.path.dirname(os.path.abspath(path)), image)
    resolution = _number_field(doc, path, 'resolution')
    if resolution <= 0:
        raise MapFileError(path, 'resolution', f'must be positive [m/cell], got {resolution}')
    origin = _required(doc, path, 'origin')
    values = [_finite_number(v) for v in origin] if _is_sequence(origin) else []
    if len(values) != 3 or None in values:
        raise MapFileError(path, 'origin', f'expected [x, y, yaw] (3 numbers), got {origin!r}')
    free_thresh = _number_field(doc, path, 'free_thresh')
    occupied_thresh = _number_field(doc, path, 'occupied_thresh')
    mode = doc.get('mode', 'trinary')
    if mode is None:
        mode = 'trinary'
    if not isinstance(mode, str) or mode.lower() not in _MODES:
        raise MapFileError(path, 'mode', f'expected one of {", ".join(_MODES)}, got {mode!r}')
    mode = mode.lower()
    negate = _required(doc, path, 'negate')
    if isinstance(negate, (bool, np.bool_)):
        negate = bool(negate)
    elif isinstance(negate, numbers.Integral):
        negate = negate != 0
    else:
        raise MapFileError(path, 'negate', f'expected 0, 1, true or false, got {negate!r}')
    if mode == 'scale' and not free_thresh < occupied_thresh:
        raise MapFileError(path, 'free_thresh', f'must be below occupied_thresh in scale '
                           f'mode, got free_thresh {free_thresh} and occupied_thresh '
                           f'{occupied_thresh}')
    return MapYaml(path, image, resolution, tuple(values), negate, occupied_thresh,
                   free_thresh, mode)


def _image_quanta(image_path, yaml_path):
    """
    Read an image as 16-bit quanta.

    Returns ``(channels, alpha)``: ``channels`` float64 (H, W, n) holding the
    colour channels (n = 1 for grey, 3 for colour) and ``alpha`` float64
    (H, W) of alpha quanta (MaxRGB = opaque) or None when the image has no
    alpha channel.
    """
    try:
        with Image.open(image_path) as img:
            img.load()
            mode = img.mode
            transparency = img.info.get('transparency')
            if mode == '1':
                img, mode = img.convert('L'), 'L'
            if mode in ('I;16', 'I;16B', 'I;16L', 'I;16N', 'I'):
                grey = np.asarray(img, dtype=np.int64)
                if grey.min() < 0 or grey.max() > 65535:
                    raise MapFileError(yaml_path, 'image', f'{image_path}: 32-bit pixel '
                                       'values are not supported')
                return grey.astype(np.float64)[:, :, None], None
            if mode in ('P', 'PA'):
                target = 'RGBA' if (mode == 'PA' or transparency is not None) else 'RGB'
                img, mode, transparency = img.convert(target), target, None
            if mode == 'L' and transparency is not None:
                img, mode = img.convert('LA'), 'LA'
            elif mode == 'RGB' and transparency is not None:
                img, mode = img.convert('RGBA'), 'RGBA'
            elif mode not in ('L', 'LA', 'RGB', 'RGBA'):
                try:
                    img, mode = img.convert('RGB'), 'RGB'
                except (ValueError, OSError) as exc:
                    raise MapFileError(yaml_path, 'image', f'{image_path}: unsupported '
                                       f'image mode {img.mode} ({exc})') from None
            data = np.asarray(img, dtype=np.float64) * 257.0
    except FileNotFoundError:
        raise MapFileError(yaml_path, 'image', f'image file {image_path} not found') from None
    except (UnidentifiedImageError, OSError, ValueError) as exc:
        if isinstance(exc, MapFileError):
            raise
        raise MapFileError(yaml_path, 'image', f'cannot read image {image_path} '
                           f'({exc})') from None
    if data.ndim == 2:
        data = data[:, :, None]
    if mode in ('LA', 'RGBA'):
        return data[:, :, :-1], data[:, :, -1]
    return data, None


def _occupancy_from_image(meta):
    """Return the int8 OccupancyGrid data (H, W) map_server builds for ``meta`` (image rows)."""
    channels, alpha = _image_quanta(meta.image, meta.path)
    if channels.shape[2] == 1:
        # GraphicsMagick gives a grey pixel three equal colour channels; that matters
        # when the alpha value is averaged in below.
        channels = np.repeat(channels, 3, axis=2)
    if meta.mode == 'trinary' and alpha is not None:
        channels = np.concatenate([channels, alpha[:, :, None]], axis=2)
    shade = channels.sum(axis=2) / channels.shape[2] / _MAX_Q
    occ = shade if meta.negate else 1.0 - shade
    out = np.full(shade.shape, OCCUPANCY_UNKNOWN, dtype=np.int8)
    if meta.mode == 'raw':
        value = np.floor(shade * 255 + 0.5)
        ok = (value >= OCCUPANCY_FREE) & (value <= OCCUPANCY_OCCUPIED)
        out[ok] = value[ok].astype(np.int8)
        return out
    occupied = meta.occupied_thresh < occ
    free = ~occupied & (occ < meta.free_thresh)
    out[occupied] = OCCUPANCY_OCCUPIED
    out[free] = OCCUPANCY_FREE
    if meta.mode == 'scale':
        between = ~occupied & ~free
        span = meta.occupied_thresh - meta.free_thresh
        out[between] = np.rint((occ[between] - meta.free_thresh) / span * 100.0)
        if alpha is not None:
            out[alpha != _MAX_Q] = OCCUPANCY_UNKNOWN
    return out


def load_map(yaml_path, frame_id='map'):
    """
    Load a Nav2 map_server map (YAML + PGM/PNG image) as a :class:`GridMap`.

    The occupancy values are those map_server publishes for the file (see
    the module docstring); row 0 is the bottom row of the image.

    Raises
    ------
    MapFileError
        For a missing or malformed file, naming the file and the field.

    """
    meta = read_map_yaml(yaml_path)
    occupancy = np.flipud(_occupancy_from_image(meta))
    return GridMap(occupancy, meta.resolution, meta.origin, frame_id)


# --------------------------------------------------------------------------- cost grids

def load_cost(path, grid, free=None):
    """
    Load a terrain cost grid for ``grid``: int64, shape (H, W) (or (K, H, W)).

    Two encodings are accepted:

    * a map_server-style YAML (+ image): the costs are exactly the values
      map_server would publish for that file, 0..100.  Use ``mode: raw``
      to store costs 0..100 as the pixel values themselves (exact), or
      ``mode: scale`` to map grey levels linearly between the thresholds.
      Its ``resolution`` and ``origin`` must equal the map's.  An unknown
      value (-1) on a free cell is an error.
    * a ``.npy`` array of integers (or integral floats) of shape (H, W), or
      (K, H, W) for K cost layers; values on free cells must be finite and
      non-negative.

    Values on cells that are not free (``free``, default ``grid.free()``)
    are ignored and returned as 0.

    Raises
    ------
    MapFileError
        Naming the file and the field (``shape``, ``values``, ``image``...).

    """
    path = os.fspath(path)
    if free is None:
        free = grid.free()
    free = np.asarray(free, dtype=bool)
    ext = os.path.splitext(path)[1].lower()
    if ext == '.npy':
        return _load_cost_npy(path, grid, free)
    if ext in ('.yaml', '.yml'):
        return _load_cost_yaml(path, grid, free)
    raise MapFileError(path, None, f'unknown cost grid format {ext or "(no suffix)"!r}; '
                       'expected a map_server .yaml or a .npy array')


def _load_cost_yaml(path, grid, free):
    meta = read_map_yaml(path)
    values = np.flipud(_occupancy_from_image(meta)).astype(np.int64)
    if values.shape != grid.shape:
        raise MapFileError(path, 'image', f'cost image is {values.shape[1]} x '
                           f'{values.shape[0]} pixels (W x H), the map is {grid.width} x '
                           f'{grid.height}')
    if not math.isclose(meta.resolution, grid.resolution, rel_tol=1e-9, abs_tol=0.0):
        raise MapFileError(path, 'resolution', f"{meta.resolution} differs from the map's "
                           f'{grid.resolution}')
    for name, a, b in zip(('x', 'y', 'yaw'), meta.origin, grid.origin):
        if not math.isclose(a, b, rel_tol=1e-9, abs_tol=1e-9):
            raise MapFileError(path, 'origin', f"{list(meta.origin)} differs from the map's "
                               f'{list(grid.origin)} ({name})')
    unknown = free & (values < 0)
    if unknown.any():
        r, c = np.argwhere(unknown)[0]
        raise MapFileError(path, 'image', f'free map cell ({r}, {c}) has an unknown cost '
                           '(-1): every free cell needs a cost 0..100')
    return np.where(free, values, 0).astype(np.int64)


def _load_cost_npy(path, grid, free):
    try:
        arr = np.load(path, allow_pickle=False)
    except FileNotFoundError:
        raise MapFileError(path, None, 'file not found') from None
    except (OSError, ValueError, EOFError) as exc:
        raise MapFileError(path, None, f'not a readable .npy array ({exc})') from None
    if not isinstance(arr, np.ndarray):
        raise MapFileError(path, None, 'expected one array, got an archive')
    if arr.shape != grid.shape and not (arr.ndim == 3 and arr.shape[1:] == grid.shape
                                        and arr.shape[0] >= 1):
        raise MapFileError(path, 'shape', f'expected {grid.shape} (H, W) or (K, '
                           f'{grid.height}, {grid.width}) to match the map, got {arr.shape}')
    mask = np.broadcast_to(free, arr.shape)
    if arr.dtype == np.bool_:
        arr = arr.astype(np.int64)
    elif np.issubdtype(arr.dtype, np.floating):
        bad = mask & (~np.isfinite(arr) | (arr != np.floor(arr)) | (np.abs(arr) >= 2.0 ** 62))
        if bad.any():
            idx = tuple(np.argwhere(bad)[0])
            raise MapFileError(path, 'values', f'cost at {idx} is {arr[idx]!r}; costs must '
                               'be finite integers')
        arr = np.where(mask, arr, 0).astype(np.int64)
    elif np.issubdtype(arr.dtype, np.integer):
        if arr.dtype == np.uint64 and (arr[mask] >= 2 ** 62).any():
            raise MapFileError(path, 'values', 'costs of 2**62 or more are too large')
        arr = arr.astype(np.int64)
    else:
        raise MapFileError(path, 'dtype', f'expected integer costs, got dtype {arr.dtype}')
    arr = np.where(mask, arr, 0)
    neg = arr < 0
    if neg.any():
        idx = tuple(int(i) for i in np.argwhere(neg)[0])
        raise MapFileError(path, 'values', f'cost at {idx} is {arr[idx]}; costs must be '
                           'non-negative')
    return np.ascontiguousarray(arr, dtype=np.int64)


# --------------------------------------------------------------------------- MovingAI

def movingai_to_cell(x, y, height):
    """Return the grid cell ``(row, col)`` of the MovingAI point ``(x, y)`` (y from the top)."""
    return height - 1 - y, x


def cell_to_movingai(row, col, height):
    """Return the MovingAI point ``(x, y)`` of the grid cell ``(row, col)``."""
    return col, height - 1 - row


def load_movingai(path, resolution=1.0, origin=(0.0, 0.0, 0.0), frame_id='map'):
    """
    Load a MovingAI ``.map`` file as a :class:`GridMap`.

    The header is ``type octile``, ``height H``, ``width W`` (either order),
    then ``map`` and H rows of W characters: ``.`` ``G`` ``S`` passable
    (occupancy 0), ``@`` ``O`` ``T`` ``W`` blocked (100).  File row ``r``
    (counted from the top) becomes grid row ``H - 1 - r`` so that the grid
    keeps map_server's y-up convention.  The file has no scale: each cell is
    ``resolution`` metres (default 1 m) and the grid corner is at ``origin``.

    Raises
    ------
    MapFileError
        For a missing file, a malformed header (naming the header field),
        a row of the wrong length or an unknown terrain character.

    """
    path = os.fspath(path)
    try:
        with open(path, 'r', encoding='ascii', newline=None) as stream:
            lines = stream.read().split('\n')
    except FileNotFoundError:
        raise MapFileError(path, None, 'file not found') from None
    except (OSError, UnicodeDecodeError) as exc:
        raise MapFileError(path, None, f'cannot read the file as ASCII text ({exc})') from None
    header = {}
    line_no = 0
    while True:
        if line_no >= len(lines):
            missing = [k for k in ('type', 'height', 'width', 'map') if k not in header]
            raise MapFileError(path, missing[0] if missing else 'map',
                               'file ends before the map rows' if not missing else
                               'missing from the header')
        text = lines[line_no].strip()
        line_no += 1
        if not text:
            continue
        key, _, value = text.partition(' ')
        key, value = key.lower(), value.strip()
        if key == 'map' and not value:
            break
        if key not in ('type', 'height', 'width') or key in header:
            expected = [k for k in ('type', 'height', 'width', 'map') if k not in header]
            raise MapFileError(path, expected[0] if expected else 'map',
                               f'line {line_no}: expected the header line '
                               f"'{expected[0] if expected else 'map'}...', got {text[:40]!r}")
        header[key] = value
    for key in ('type', 'height', 'width'):
        if key not in header:
            raise MapFileError(path, key, "missing from the header (before 'map')")
    if header['type'].lower() != 'octile':
        raise MapFileError(path, 'type', f"expected 'octile', got {header['type']!r}")
    size = {}
    for key in ('height', 'width'):
        try:
            size[key] = int(header[key])
        except ValueError:
            size[key] = 0
        if size[key] < 1:
            raise MapFileError(path, key, f'expected a positive integer, got '
                               f'{header[key]!r}')
    height, width = size['height'], size['width']
    rows = [line.rstrip('\r') for line in lines[line_no:]]
    while rows and not rows[-1].strip():
        rows.pop()
    if len(rows) != height:
        raise MapFileError(path, 'map', f'expected {height} rows (height), found {len(rows)}')
    occupancy = np.empty((height, width), dtype=np.int8)
    for r, row in enumerate(rows):
        if len(row) != width:
            raise MapFileError(path, 'map', f'line {line_no + r + 1}: expected {width} '
                               f'characters (width), found {len(row)}')
        values = _MOVINGAI_TABLE[np.frombuffer(row.encode('ascii'), dtype=np.uint8)]
        unknown = values < 0
        if unknown.any():
            c = int(np.argmax(unknown))
            raise MapFileError(path, 'map', f'line {line_no + r + 1}, column {c + 1}: unknown '
                               f'terrain character {row[c]!r} (passable: . G S; blocked: '
                               '@ O T W)')
        occupancy[height - 1 - r] = values
    return GridMap(occupancy, resolution, tuple(origin), frame_id)


# --------------------------------------------------------------------------- saving

def save_map(yaml_path, grid, mode='trinary', image_format='pgm', occupied_thresh=0.65,
             free_thresh=0.196):
    """
    Write ``grid`` as a map_server YAML file and an image next to it.

    The image is ``<yaml stem>.<image_format>`` (``pgm`` or ``png``) and the
    pixels follow ``map_saver`` (``tryWriteMapToFile``):

    * ``trinary``: unknown -> 205, ``value <= rint(free_thresh * 100)`` -> 254,
      ``value >= rint(occupied_thresh * 100)`` -> 0, anything else -> 205.
      Lossless for grids holding only 0, 100 and -1 with the default
      thresholds (0.196 as ROS 1's map_saver: with 0.25 the grey 205 would
      load back as free).
    * ``raw``: the value itself as the pixel, unknown -> 255; lossless for
      every grid, and the way to store a cost grid of 0..100.

    Returns
    -------
    str
        The path of the image written.

    """
    if not isinstance(grid, GridMap):
        raise InvalidParameter(f'grid: expected a GridMap, got {type(grid).__name__}')
    if mode not in ('trinary', 'raw'):
        raise InvalidParameter(f"mode: expected 'trinary' or 'raw', got {mode!r}")
    if image_format not in ('pgm', 'png'):
        raise InvalidParameter(f"image_format: expected 'pgm' or 'png', got {image_format!r}")
    occ_t, free_t = _finite_number(occupied_thresh), _finite_number(free_thresh)
    if occ_t is None or free_t is None or not 0.0 <= free_t < occ_t <= 1.0:
        raise InvalidParameter(f'thresholds: need 0 <= free_thresh < occupied_thresh <= 1, '
                               f'got {free_thresh!r} and {occupied_thresh!r}')
    yaml_path = os.fspath(yaml_path)
    stem = os.path.splitext(os.path.basename(yaml_path))[0]
    image_name = f'{stem}.{image_format}'
    image_path = os.path.join(os.path.dirname(os.path.abspath(yaml_path)), image_name)
    cells = grid.occupancy.astype(np.int64)
    unknown = cells < 0
    if mode == 'trinary':
        pixels = np.full(cells.shape, 205, dtype=np.uint8)
        pixels[~unknown & (cells <= int(np.rint(free_t * 100.0)))] = 254
        pixels[~unknown & (cells >= int(np.rint(occ_t * 100.0)))] = 0
    else:
        pixels = np.where(unknown, 255, cells).astype(np.uint8)
    Image.fromarray(np.ascontiguousarray(np.flipud(pixels))).save(
        image_path, format='PPM' if image_format == 'pgm' else 'PNG')
    doc = {
        'image': image_name,
        'mode': mode,
        'resolution': float(grid.resolution),
        'origin': [float(v) for v in grid.origin],
        'negate': 0,
        'occupied_thresh': occ_t,
        'free_thresh': free_t,
    }
    with open(yaml_path, 'w', encoding='utf-8') as stream:
        yaml.safe_dump(doc, stream, sort_keys=False, default_flow_style=None)
    return image_path
