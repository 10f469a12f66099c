"""
Every error class lives in cellmap_planner.errors, with the Nav2 code that fits.

Also the one role -> error table and the old import paths of moved errors.
"""

import importlib
import inspect
import pickle
import pkgutil

import cellmap_planner
from cellmap_planner import cli, errors
from cellmap_planner.grid import as_cells
from cellmap_planner.io import maps
import numpy as np
import pytest

# nav2_msgs/action/ComputePathToPose result codes (Jazzy).
COMPUTE_PATH_TO_POSE = {
    'NONE': 0, 'UNKNOWN': 200, 'INVALID_PLANNER': 201, 'TF_ERROR': 202,
    'START_OUTSIDE_MAP': 203, 'GOAL_OUTSIDE_MAP': 204, 'START_OCCUPIED': 205,
    'GOAL_OCCUPIED': 206, 'TIMEOUT': 207, 'NO_VALID_PATH': 208,
}
EXPECTED_CODES = {
    'PlannerError': 'UNKNOWN', 'InvalidParameter': 'INVALID_PLANNER', 'InvalidGrid': 'UNKNOWN',
    'GridTooLarge': 'UNKNOWN', 'MapFileError': 'UNKNOWN', 'FrameMismatch': 'TF_ERROR',
    'InvalidStart': 'START_OUTSIDE_MAP', 'StartOutsideMap': 'START_OUTSIDE_MAP',
    'StartOccupied': 'START_OCCUPIED', 'InvalidGoal': 'GOAL_OUTSIDE_MAP',
    'GoalOutsideMap': 'GOAL_OUTSIDE_MAP', 'GoalOccupied': 'GOAL_OCCUPIED',
    'NoValidPath': 'NO_VALID_PATH', 'DatabaseTooLarge': 'UNKNOWN',
    # A superseded build is internal, not a timeout a client sees.
    'BuildCancelled': 'UNKNOWN',
    'NotReady': 'UNKNOWN', 'PlannerTimedOut': 'TIMEOUT', 'RequestDropped': 'UNKNOWN',
    'DatabaseFileError': 'UNKNOWN', 'StaleDatabase': 'UNKNOWN', 'CorruptDatabase': 'UNKNOWN',
    # Asking an approximate database for exact counts is a misuse of the planner.
    'CountsUnavailable': 'INVALID_PLANNER',
}


def error_classes(module):
    return {name: cls for name, cls in vars(module).items()
            if inspect.isclass(cls) and issubclass(cls, errors.PlannerError)}


def test_each_error_has_its_nav2_code():
    classes = error_classes(errors)
    assert set(classes) == set(EXPECTED_CODES)
    assert set(classes) <= set(errors.__all__)
    for name, cls in classes.items():
        assert cls.error_code == COMPUTE_PATH_TO_POSE[EXPECTED_CODES[name]], name
    for name, code in COMPUTE_PATH_TO_POSE.items():
        if f'NAV2_{name}' in errors.__all__:
            assert getattr(errors, f'NAV2_{name}') == code
    assert errors.NAV2_TIMEOUT == errors.PlannerTimedOut.error_code
    assert errors.BuildCancelled.error_code != errors.NAV2_TIMEOUT


def test_errors_about_inputs_are_value_errors_and_timeouts_are_not_ready():
    for cls in (errors.InvalidParameter, errors.InvalidGrid, errors.GridTooLarge,
                errors.MapFileError, errors.FrameMismatch, errors.InvalidStart,
                errors.InvalidGoal):
        assert issubclass(cls, ValueError), cls
    assert issubclass(errors.GridTooLarge, errors.InvalidGrid)
    assert issubclass(errors.PlannerTimedOut, errors.NotReady)


def test_no_error_class_is_defined_outside_errors():
    # The ROS-free modules here; test/ros checks the ROS side the same way.
    for info in pkgutil.walk_packages(cellmap_planner.__path__, 'cellmap_planner.'):
        if info.name.split('.')[1] == 'ros':
            continue
        module = importlib.import_module(info.name)
        for name, cls in error_classes(module).items():
            assert cls.__module__ == 'cellmap_planner.errors', f'{info.name}.{name}'


def test_map_file_error_keeps_its_fields_and_old_path():
    assert maps.MapFileError is errors.MapFileError
    exc = errors.MapFileError('/tmp/m.yaml', 'origin', 'expected [x, y, yaw]')
    assert str(exc) == "/tmp/m.yaml: field 'origin': expected [x, y, yaw]"
    back = pickle.loads(pickle.dumps(exc))
    assert (type(back), back.path, back.field, back.detail, str(back)) == \
        (errors.MapFileError, exc.path, exc.field, exc.detail, str(exc))
    assert str(errors.MapFileError('/tmp/m.yaml', None, 'file not found')) == \
        '/tmp/m.yaml: file not found'


def test_one_role_table():
    table = errors.ROLE_ERRORS
    assert table['start'] == (errors.InvalidStart, errors.StartOutsideMap, errors.StartOccupied)
    assert table['goal'] == (errors.InvalidGoal, errors.GoalOutsideMap, errors.GoalOccupied)
    assert table['cell'] == (errors.InvalidParameter, errors.StartOutsideMap, None)
    assert table['goal'].occupied is errors.GoalOccupied
    with pytest.raises(TypeError):
        table['start'] = table['goal']
    assert cli.ROLE_ERRORS is table
    free = np.ones((3, 3), dtype=bool)
    free[1, 1] = False
    for role in ('start', 'goal'):
        invalid, outside, occupied = table[role]
        with pytest.raises(invalid):
            as_cells([], free, role)
        with pytest.raises(outside):
            as_cells((3, 0), free, role)
        with pytest.raises(occupied):
            as_cells((1, 1), free, role)
    assert as_cells((1, 1), free, 'cell').tolist() == [4]
    with pytest.raises(errors.InvalidParameter):
        as_cells('x', free, 'cell')
