"""Map files: map_server YAML maps, cost grids, MovingAI maps, saving; bad files."""

import math
import os

from cellmap_planner.conventions import cell_to_world, world_to_cell
from cellmap_planner.errors import InvalidGrid, InvalidParameter, PlannerError
from cellmap_planner.io.maps import (cell_to_movingai, GridMap, load_cost, load_map,
                                     load_movingai, MapFileError, movingai_to_cell,
                                     read_map_yaml, save_map)
import numpy as np
from PIL import Image
import pytest

REPO = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

BASE = {'resolution': 0.05, 'origin': [0.0, 0.0, 0.0], 'negate': 0,
        'occupied_thresh': 0.65, 'free_thresh': 0.25}


def write_yaml(path, fields):
    """Write a YAML map file by hand (no PyYAML, to control every token)."""
    lines = []
    for key, value in fields.items():
        lines.append(f'{key}: {value}')
    path.write_text('\n'.join(lines) + '\n')
    return path


def map_files(tmp_path, pixels, name='map.pgm', mode=None, image_mode=None, **fields):
    """Write ``pixels`` (image rows, top first) as an image and a YAML naming it."""
    arr = np.asarray(pixels)
    img = Image.fromarray(arr, mode=image_mode) if image_mode else Image.fromarray(arr)
    img_path = tmp_path / name
    img_path.parent.mkdir(parents=True, exist_ok=True)
    img.save(img_path)
    doc = dict(BASE)
    doc['image'] = name
    if mode is not None:
        doc['mode'] = mode
    doc.update(fields)
    return write_yaml(tmp_path / 'map.yaml', doc)


def grey(values):
    return np.array(values, dtype=np.uint8)


# --------------------------------------------------------------------------- trinary

def test_trinary_pgm_values_and_row_flip(tmp_path):
    # Image rows top first; map_server puts the image's bottom row at grid row 0.
    yaml_path = map_files(tmp_path, grey([[0, 254, 128],
                                          [255, 0, 0]]))
    grid = load_map(yaml_path)
    assert grid.occupancy.dtype == np.int8
    assert grid.shape == (2, 3)
    np.testing.assert_array_equal(grid.occupancy, [[0, 100, 100],
                                                   [100, 0, -1]])
    assert grid.resolution == 0.05
    assert grid.origin == (0.0, 0.0, 0.0)
    assert grid.frame_id == 'map'


def test_trinary_thresholds_are_strict(tmp_path):
    # occ = 1 - v / 255.  Occupied needs occupied_thresh < occ, free needs occ < free_thresh.
    # v = 89: occ 0.651 > 0.65 -> 100; v = 90: occ 0.647 -> unknown.
    # v = 192: occ 0.247 < 0.25 -> 0; v = 191: occ 0.251 -> unknown.
    grid = load_map(map_files(tmp_path, grey([[89, 90, 191, 192]])))
    np.testing.assert_array_equal(grid.occupancy, [[100, -1, -1, 0]])
    # Black is occ = 1.0 exactly: not above an occupied_thresh of 1.0.
    # White is occ = 0.0 exactly: not below a free_thresh of 0.0.
    grid = load_map(map_files(tmp_path, grey([[0, 255]]), occupied_thresh=1.0,
                              free_thresh=0.0))
    np.testing.assert_array_equal(grid.occupancy, [[-1, -1]])


@pytest.mark.parametrize('negate', ['1', 'true', 'True'])
def test_negate_swaps_black_and_white(tmp_path, negate):
    grid = load_map(map_files(tmp_path, grey([[0, 255, 205]]), negate=negate))
    # occ = shade: white occupied, black free, 205 -> occ 0.804 -> occupied.
    np.testing.assert_array_equal(grid.occupancy, [[0, 100, 100]])


def test_negate_false_spelling(tmp_path):
    grid = load_map(map_files(tmp_path, grey([[0, 255]]), negate='false'))
    np.testing.assert_array_equal(grid.occupancy, [[100, 0]])


def test_mode_defaults_to_trinary_and_ignores_case(tmp_path):
    pixels = grey([[0, 128, 255]])
    default = load_map(map_files(tmp_path, pixels))
    upper = load_map(map_files(tmp_path, pixels, mode='Trinary'))
    np.testing.assert_array_equal(default.occupancy, [[100, -1, 0]])
    np.testing.assert_array_equal(upper.occupancy, default.occupancy)


# --------------------------------------------------------------------------- scale and raw

def test_scale_mode_interpolates_between_thresholds(tmp_path):
    # v = 140: occ = 115 / 255 = 0.45098; (0.45098 - 0.25) / 0.4 * 100 = 50.25 -> 50.
    # v = 100: occ = 0.60784 -> 89.46 -> 89.   v = 180: occ = 0.29412 -> 11.03 -> 11.
    grid = load_map(map_files(tmp_path, grey([[0, 100, 140, 180, 255]]), mode='scale'))
    np.testing.assert_array_equal(grid.occupancy, [[100, 89, 50, 11, 0]])


def test_scale_mode_unknown_where_not_opaque(tmp_path):
    la = np.zeros((1, 3, 2), dtype=np.uint8)
    la[0, :, 0] = [140, 140, 0]
    la[0, :, 1] = [255, 128, 0]
    grid = load_map(map_files(tmp_path, la, name='map.png', mode='scale', image_mode='LA'))
    np.testing.assert_array_equal(grid.occupancy, [[50, -1, -1]])


def test_trinary_mode_averages_alpha_in_as_map_server_does(tmp_path):
    # map_server averages R, G, B and the alpha value in trinary mode.  An opaque grey
    # 205 becomes (3 * 205 + 255) / 4 = 217.5: occ 0.147 < 0.196 -> free, while the
    # same grey without an alpha channel has occ 0.196078 > 0.196 -> unknown.
    # A transparent black pixel is (0 + 0) / 4 -> occ 1.0 -> occupied.
    rgba = np.array([[[205, 205, 205, 255], [0, 0, 0, 255], [0, 0, 0, 0]]], dtype=np.uint8)
    grid = load_map(map_files(tmp_path, rgba, name='map.png', free_thresh=0.196))
    np.testing.assert_array_equal(grid.occupancy, [[0, 100, 100]])
    plain = load_map(map_files(tmp_path, grey([[205]]), name='plain.png', free_thresh=0.196))
    np.testing.assert_array_equal(plain.occupancy, [[-1]])


def test_raw_mode_is_the_pixel_value_and_ignores_negate(tmp_path):
    pixels = grey([[0, 1, 50, 100, 101, 255]])
    for negate in (0, 1):
        grid = load_map(map_files(tmp_path, pixels, mode='raw', negate=negate))
        np.testing.assert_array_equal(grid.occupancy, [[0, 1, 50, 100, -1, -1]])


def test_colour_png_uses_the_channel_mean(tmp_path):
    # (255, 0, 0): shade 1/3, occ 0.667 -> occupied.  (0, 255, 255): occ 0.333 -> unknown.
    # (255, 255, 200): shade 0.928, occ 0.072 -> free.
    rgb = np.array([[[255, 0, 0], [0, 255, 255], [255, 255, 200]]], dtype=np.uint8)
    grid = load_map(map_files(tmp_path, rgb, name='map.png'))
    np.testing.assert_array_equal(grid.occupancy, [[100, -1, 0]])


def test_png_and_pgm_give_the_same_grid(tmp_path):
    pixels = np.random.default_rng(1).integers(0, 256, size=(7, 9)).astype(np.uint8)
    for mode in ('trinary', 'scale', 'raw'):
        a = load_map(map_files(tmp_path, pixels, name='a.pgm', mode=mode)).occupancy
        b = load_map(map_files(tmp_path, pixels, name='b.png', mode=mode)).occupancy
        np.testing.assert_array_equal(a, b)


def test_sixteen_bit_grey_images(tmp_path):
    # 16-bit values are read exactly: 25700 = 100 * 257 is raw value 100.
    pixels = np.array([[0, 25700, 65535]], dtype=np.uint16)
    Image.fromarray(pixels).save(tmp_path / 'deep.png')
    write_yaml(tmp_path / 'deep.yaml', dict(BASE, image='deep.png', mode='raw'))
    np.testing.assert_array_equal(load_map(tmp_path / 'deep.yaml').occupancy, [[0, 100, -1]])
    write_yaml(tmp_path / 'deep.yaml', dict(BASE, image='deep.png'))
    np.testing.assert_array_equal(load_map(tmp_path / 'deep.yaml').occupancy, [[100, -1, 0]])


def test_palette_png_with_transparency(tmp_path):
    img = Image.new('P', (2, 1))
    img.putpalette([0, 0, 0, 255, 255, 255] + [0] * 762)
    img.putdata([0, 1])
    img.save(tmp_path / 'pal.png', transparency=1)
    write_yaml(tmp_path / 'pal.yaml', dict(BASE, image='pal.png', mode='scale'))
    # Palette entry 1 is transparent: unknown in scale mode.
    np.testing.assert_array_equal(load_map(tmp_path / 'pal.yaml').occupancy, [[100, -1]])


# --------------------------------------------------------------------------- other fields

def test_origin_and_resolution(tmp_path):
    grid = load_map(map_files(tmp_path, grey([[255, 255]]), resolution=0.25,
                              origin='[-1.5, 2.0, 0.0]'))
    assert grid.resolution == 0.25
    assert grid.origin == (-1.5, 2.0, 0.0)
    assert grid.cell_to_world(0, 1) == cell_to_world(0, 1, -1.5, 2.0, 0.25)
    assert grid.world_to_cell(-1.2, 2.1) == world_to_cell(-1.2, 2.1, -1.5, 2.0, 0.25)


def test_rotated_origin_round_trips_cells(tmp_path):
    grid = GridMap(np.zeros((4, 5), dtype=np.int8), 0.5, (1.0, 2.0, math.pi / 2))
    x, y = grid.cell_to_world(1, 3)
    # Yaw 90 degrees: the grid's x axis points along world +y.
    assert math.isclose(x, 1.0 - 1.5 * 0.5) and math.isclose(y, 2.0 + 3.5 * 0.5)
    for row in range(4):
        for col in range(5):
            assert grid.world_to_cell(*grid.cell_to_world(row, col)) == (row, col)


def test_relative_image_path_is_relative_to_the_yaml_folder(tmp_path, monkeypatch):
    sub = tmp_path / 'maps'
    map_files(sub, grey([[0]]), name='img/m.pgm')
    monkeypatch.chdir(tmp_path)
    assert read_map_yaml('maps/map.yaml').image == str(sub / 'img' / 'm.pgm')
    np.testing.assert_array_equal(load_map('maps/map.yaml').occupancy, [[100]])


def test_absolute_image_path(tmp_path):
    elsewhere = tmp_path / 'elsewhere'
    elsewhere.mkdir()
    Image.fromarray(grey([[255, 0]])).save(elsewhere / 'abs.pgm')
    write_yaml(tmp_path / 'map.yaml', dict(BASE, image=str(elsewhere / 'abs.pgm')))
    np.testing.assert_array_equal(load_map(tmp_path / 'map.yaml').occupancy, [[0, 100]])


def test_extra_fields_are_ignored(tmp_path):
    grid = load_map(map_files(tmp_path, grey([[0]]), extra_layer='"whatever"'))
    np.testing.assert_array_equal(grid.occupancy, [[100]])


# --------------------------------------------------------------------------- bad files

def expect_error(path, field, *fragments):
    with pytest.raises(MapFileError) as info:
        load_map(path)
    err = info.value
    assert isinstance(err, PlannerError) and isinstance(err, ValueError)
    assert err.field == field
    assert str(path) in str(err)
    if field is not None:
        assert f"'{field}'" in str(err)
    for fragment in fragments:
        assert fragment in str(err)
    return err


@pytest.mark.parametrize('field', ['image', 'resolution', 'origin', 'negate',
                                   'occupied_thresh', 'free_thresh'])
def test_missing_field(tmp_path, field):
    path = map_files(tmp_path, grey([[0]]))
    doc = dict(BASE, image='map.pgm')
    del doc[field]
    write_yaml(path, doc)
    expect_error(path, field, 'missing')


@pytest.mark.parametrize('field, value', [
    ('resolution', '"fine"'), ('resolution', '-0.1'), ('resolution', '0'),
    ('resolution', 'true'), ('resolution', '.nan'),
    ('origin', '[0.0, 0.0]'), ('origin', '[0, 0, "a"]'), ('origin', '5'),
    ('negate', '0.5'), ('negate', '"yes please"'),
    ('occupied_thresh', '"high"'), ('free_thresh', '[0.2]'),
    ('mode', 'fancy'), ('mode', '3'),
    ('image', '""'), ('image', '42'),
])
def test_wrong_type_or_value(tmp_path, field, value):
    path = map_files(tmp_path, grey([[0]]))
    doc = dict(BASE, image='map.pgm')
    doc[field] = value
    write_yaml(path, doc)
    expect_error(path, field)


def test_scale_mode_needs_ordered_thresholds(tmp_path):
    path = map_files(tmp_path, grey([[0]]), mode='scale', occupied_thresh=0.3, free_thresh=0.3)
    expect_error(path, 'free_thresh', 'scale')


def test_missing_image(tmp_path):
    path = write_yaml(tmp_path / 'map.yaml', dict(BASE, image='nowhere.pgm'))
    expect_error(path, 'image', 'nowhere.pgm', 'not found')


def test_image_that_is_not_an_image(tmp_path):
    (tmp_path / 'junk.pgm').write_bytes(b'this is not a picture')
    path = write_yaml(tmp_path / 'map.yaml', dict(BASE, image='junk.pgm'))
    expect_error(path, 'image', 'junk.pgm')


def test_missing_yaml_file(tmp_path):
    expect_error(tmp_path / 'absent.yaml', None, 'not found')


def test_yaml_syntax_error(tmp_path):
    path = tmp_path / 'map.yaml'
    path.write_text('image: map.pgm\norigin: [0, 0\n')
    expect_error(path, None, 'YAML')


def test_yaml_that_is_not_a_mapping(tmp_path):
    path = tmp_path / 'map.yaml'
    path.write_text('- image\n- resolution\n')
    expect_error(path, None, 'mapping')


# --------------------------------------------------------------------------- GridMap

def test_free_thresholds_and_unknown():
    grid = GridMap(np.array([[-1, 0, 64, 65, 100]], dtype=np.int8), 1.0, (0, 0, 0))
    np.testing.assert_array_equal(grid.free(), [[False, True, True, False, False]])
    np.testing.assert_array_equal(grid.free(allow_unknown=True),
                                  [[True, True, True, False, False]])
    np.testing.assert_array_equal(grid.free(occupied_threshold=50),
                                  [[False, True, False, False, False]])
    np.testing.assert_array_equal(grid.free(occupied_threshold=101),
                                  [[False, True, True, True, True]])
    with pytest.raises(InvalidParameter):
        grid.free(occupied_threshold='high')


def test_gridmap_is_read_only_and_validated():
    grid = GridMap([[0, 100]], 0.5, [1, 2, 0])
    assert grid.occupancy.dtype == np.int8
    assert grid.origin == (1.0, 2.0, 0.0)
    with pytest.raises(ValueError):
        grid.occupancy[0, 0] = 5
    with pytest.raises(InvalidGrid):
        GridMap([[0, 101]], 0.5, (0, 0, 0))
    with pytest.raises(InvalidGrid):
        GridMap([[0.0, 1.0]], 0.5, (0, 0, 0))
    with pytest.raises(InvalidGrid):
        GridMap(np.zeros(3, dtype=np.int8), 0.5, (0, 0, 0))
    with pytest.raises(InvalidGrid):
        GridMap([[0]], 0.0, (0, 0, 0))
    with pytest.raises(InvalidGrid):
        GridMap([[0]], 1.0, (0, 0))


# --------------------------------------------------------------------------- saving

def test_save_map_trinary_round_trip(tmp_path):
    occ = np.array([[0, 100, -1], [100, 0, 0]], dtype=np.int8)
    grid = GridMap(occ, 0.2, (1.0, -3.0, 0.5))
    image = save_map(tmp_path / 'saved.yaml', grid)
    assert os.path.basename(image) == 'saved.pgm'
    assert Image.open(image).format == 'PPM'
    back = load_map(tmp_path / 'saved.yaml')
    np.testing.assert_array_equal(back.occupancy, occ)
    assert back.resolution == 0.2 and back.origin == (1.0, -3.0, 0.5)
    meta = read_map_yaml(tmp_path / 'saved.yaml')
    assert (meta.mode, meta.negate, meta.occupied_thresh, meta.free_thresh) == \
        ('trinary', False, 0.65, 0.196)


def test_save_map_trinary_follows_map_saver_for_values_in_between(tmp_path):
    # map_saver: <= rint(free_thresh * 100) -> free pixel, >= rint(occupied_thresh * 100)
    # -> occupied pixel, anything else -> unknown grey.
    grid = GridMap(np.array([[20, 21, 64, 65]], dtype=np.int8), 1.0, (0, 0, 0))
    save_map(tmp_path / 's.yaml', grid)
    np.testing.assert_array_equal(load_map(tmp_path / 's.yaml').occupancy, [[0, -1, -1, 100]])


@pytest.mark.parametrize('image_format', ['pgm', 'png'])
def test_save_map_raw_is_lossless(tmp_path, image_format):
    occ = np.random.default_rng(5).integers(-1, 101, size=(6, 8)).astype(np.int8)
    grid = GridMap(occ, 0.1, (0, 0, 0))
    save_map(tmp_path / 'raw.yaml', grid, mode='raw', image_format=image_format)
    np.testing.assert_array_equal(load_map(tmp_path / 'raw.yaml').occupancy, occ)


def test_save_map_bad_arguments(tmp_path):
    grid = GridMap([[0]], 1.0, (0, 0, 0))
    with pytest.raises(InvalidParameter):
        save_map(tmp_path / 'x.yaml', grid, mode='scale')
    with pytest.raises(InvalidParameter):
        save_map(tmp_path / 'x.yaml', grid, image_format='jpg')
    with pytest.raises(InvalidParameter):
        save_map(tmp_path / 'x.yaml', grid, free_thresh=0.7)
    with pytest.raises(InvalidParameter):
        save_map(tmp_path / 'x.yaml', np.zeros((2, 2)))


# --------------------------------------------------------------------------- cost grids

@pytest.fixture
def small_grid():
    # 2 x 3, cell (1, 2) (top right) is an obstacle.
    return GridMap(np.array([[0, 0, 0], [0, 0, 100]], dtype=np.int8), 0.05, (0, 0, 0))


def test_cost_yaml_raw(tmp_path, small_grid):
    # Image rows top first: the top row is grid row 1.
    path = map_files(tmp_path, grey([[7, 100, 255], [0, 3, 42]]), mode='raw')
    cost = load_cost(path, small_grid)
    assert cost.dtype == np.int64
    # The unknown (255) pixel lies on the obstacle: ignored, returned as 0.
    np.testing.assert_array_equal(cost, [[0, 3, 42], [7, 100, 0]])


def test_cost_yaml_scale(tmp_path, small_grid):
    path = map_files(tmp_path, grey([[0, 100, 140], [180, 255, 255]]), mode='scale')
    np.testing.assert_array_equal(load_cost(path, small_grid), [[11, 0, 0], [100, 89, 0]])


def test_cost_yaml_errors(tmp_path, small_grid):
    path = map_files(tmp_path, grey([[0, 0, 0, 0]]), mode='raw')
    with pytest.raises(MapFileError) as info:
        load_cost(path, small_grid)
    assert info.value.field == 'image' and str(path) in str(info.value)
    path = map_files(tmp_path, grey([[1, 1, 1], [1, 1, 1]]), mode='raw', resolution=0.1)
    with pytest.raises(MapFileError) as info:
        load_cost(path, small_grid)
    assert info.value.field == 'resolution'
    path = map_files(tmp_path, grey([[1, 1, 1], [1, 1, 1]]), mode='raw', origin='[1, 0, 0]')
    with pytest.raises(MapFileError) as info:
        load_cost(path, small_grid)
    assert info.value.field == 'origin'
    # An unknown value on a free cell.
    path = map_files(tmp_path, grey([[1, 1, 1], [255, 1, 1]]), mode='raw')
    with pytest.raises(MapFileError) as info:
        load_cost(path, small_grid)
    assert info.value.field == 'image' and '(0, 0)' in str(info.value)


def test_cost_npy(tmp_path, small_grid):
    np.save(tmp_path / 'c.npy', np.array([[1, 2, 3], [4, 5, 6]], dtype=np.int32))
    np.testing.assert_array_equal(load_cost(tmp_path / 'c.npy', small_grid),
                                  [[1, 2, 3], [4, 5, 0]])
    np.save(tmp_path / 'f.npy', np.array([[1.0, 2.0, 3.0], [4.0, 5.0, np.nan]]))
    np.testing.assert_array_equal(load_cost(tmp_path / 'f.npy', small_grid),
                                  [[1, 2, 3], [4, 5, 0]])
    layers = np.arange(12).reshape(2, 2, 3)
    np.save(tmp_path / 'k.npy', layers)
    cost = load_cost(tmp_path / 'k.npy', small_grid)
    assert cost.shape == (2, 2, 3) and cost.dtype == np.int64
    assert cost[1, 1, 2] == 0 and cost[1, 1, 1] == 10


@pytest.mark.parametrize('array, field', [
    (np.zeros((3, 2)), 'shape'),
    (np.zeros((2, 3, 1)), 'shape'),
    (np.array([[1.5, 0, 0], [0, 0, 0]]), 'values'),
    (np.array([[np.inf, 0, 0], [0, 0, 0]]), 'values'),
    (np.array([[-1, 0, 0], [0, 0, 0]]), 'values'),
    (np.array([['a', 'b', 'c'], ['d', 'e', 'f']]), 'dtype'),
])
def test_cost_npy_bad(tmp_path, small_grid, array, field):
    np.save(tmp_path / 'bad.npy', array)
    with pytest.raises(MapFileError) as info:
        load_cost(tmp_path / 'bad.npy', small_grid)
    assert info.value.field == field
    assert str(tmp_path / 'bad.npy') in str(info.value)


def test_cost_file_unreadable_or_unknown_format(tmp_path, small_grid):
    for name in ('absent.npy', 'absent.yaml'):
        with pytest.raises(MapFileError) as info:
            load_cost(tmp_path / name, small_grid)
        assert name in str(info.value)
    (tmp_path / 'junk.npy').write_bytes(b'not numpy')
    with pytest.raises(MapFileError):
        load_cost(tmp_path / 'junk.npy', small_grid)
    np.save(tmp_path / 'obj.npy', np.array([{'a': 1}], dtype=object), allow_pickle=True)
    with pytest.raises(MapFileError):
        load_cost(tmp_path / 'obj.npy', small_grid)
    with pytest.raises(MapFileError) as info:
        load_cost(tmp_path / 'cost.csv', small_grid)
    assert '.csv' in str(info.value)


# --------------------------------------------------------------------------- MovingAI

MOVINGAI = 'type octile\nheight 3\nwidth 4\nmap\n....\n@.G.\nTSWO\n'


def test_movingai_rows_and_terrain(tmp_path):
    path = tmp_path / 'm.map'
    path.write_text(MOVINGAI)
    grid = load_movingai(path)
    # File row 0 (top) is grid row 2 (highest y).
    np.testing.assert_array_equal(grid.occupancy, [[100, 0, 100, 100],
                                                   [100, 0, 0, 0],
                                                   [0, 0, 0, 0]])
    assert grid.resolution == 1.0 and grid.origin == (0.0, 0.0, 0.0)
    # The MovingAI point (x=0, y=1) is the '@' on the second text line.
    assert movingai_to_cell(0, 1, grid.height) == (1, 0)
    assert grid.occupancy[movingai_to_cell(0, 1, grid.height)] == 100
    assert cell_to_movingai(*movingai_to_cell(3, 2, 3), 3) == (3, 2)


def test_movingai_crlf_width_first_and_scale(tmp_path):
    path = tmp_path / 'm.map'
    path.write_bytes(b'type octile\r\nwidth 2\r\nheight 2\r\nmap\r\n.@\r\n..\r\n\r\n')
    grid = load_movingai(path, resolution=0.5, origin=(1.0, 1.0, 0.0))
    np.testing.assert_array_equal(grid.occupancy, [[0, 0], [0, 100]])
    assert grid.resolution == 0.5 and grid.origin == (1.0, 1.0, 0.0)


@pytest.mark.parametrize('text, field, fragment', [
    ('hello world\nheight 3\n', 'type', 'line 1'),
    ('type hex\nheight 1\nwidth 1\nmap\n.\n', 'type', 'hex'),
    ('type octile\nheight x\nwidth 1\nmap\n.\n', 'height', "'x'"),
    ('type octile\nheight 1\nwidth -2\nmap\n.\n', 'width', '-2'),
    ('type octile\nheight 1\nmap\n.\n', 'width', 'missing'),
    ('type octile\nheight 2\nwidth 2\n', 'map', 'missing'),
    ('type octile\nheight 3\nwidth 2\nmap\n..\n..\n', 'map', '3 rows'),
    ('type octile\nheight 2\nwidth 2\nmap\n..\n.\n', 'map', 'line 6'),
    ('type octile\nheight 1\nwidth 3\nmap\n.?.\n', 'map', "'?'"),
    ('', 'type', 'missing'),
])
def test_movingai_bad_files(tmp_path, text, field, fragment):
    path = tmp_path / 'bad.map'
    path.write_text(text)
    with pytest.raises(MapFileError) as info:
        load_movingai(path)
    assert info.value.field == field
    assert str(path) in str(info.value)
    assert fragment in str(info.value)


def test_movingai_missing_file(tmp_path):
    with pytest.raises(MapFileError) as info:
        load_movingai(tmp_path / 'none.map')
    assert 'not found' in str(info.value)


@pytest.mark.parametrize('name, size', [('arena.map', 49), ('maze-32-32-2.map', 32),
                                        ('random-64-64-20.map', 64)])
def test_shipped_movingai_maps(name, size):
    path = os.path.join(REPO, 'config', 'maps', name)
    grid = load_movingai(path)
    assert grid.shape == (size, size)
    with open(path) as stream:
        rows = stream.read().split('\n')[4:4 + size]
    passable = sum(ch in '.GS' for row in rows for ch in row)
    assert int((grid.occupancy == 0).sum()) == passable
    # The top text line is the last grid row.
    np.testing.assert_array_equal(grid.occupancy[-1] == 0, [ch in '.GS' for ch in rows[0]])
