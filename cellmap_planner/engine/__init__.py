"""
The engine: build and query kernels behind :mod:`cellmap_planner.database`.

Two kernel families implement one interface (:class:`.interface.Engine`)
and compute identical databases and answers: the compiled numba kernels
(:mod:`.compiled`, default when numba imports) and the numpy ones
(:mod:`.label_setting` and :mod:`.numpy_query`).  The paper's iterative
update (:mod:`.iterative`) is a second build method, in numpy.  The rules
every engine shares live in :mod:`.common`; the approximate builds in
:mod:`.approx`; the label stores a database queries (exact and
approximate, one interface) in :mod:`.stores`.  Nothing here imports the
database facade, files, pictures or ROS.
"""

from . import compiled
from .compiled import CompiledEngine
from .iterative import iterative
from .numpy_query import NumpyEngine
from ..errors import InvalidParameter

__all__ = ['KERNELS', 'METHODS', 'get_engine', 'iterative']

#: Values of the ``kernel`` argument.
KERNELS = ('auto', 'numba', 'numpy')
#: Build methods: the label-setting search of an engine, or the paper's update.
METHODS = ('label_setting', 'iterative')

_ENGINES = {'numpy': NumpyEngine()}
if compiled.AVAILABLE:
    _ENGINES['numba'] = CompiledEngine()


def get_engine(kernel='auto'):
    """
    Return the engine a ``kernel`` argument selects, or raise InvalidParameter.

    ``'auto'`` is numba when it imports, else numpy.
    """
    if not isinstance(kernel, str) or kernel not in KERNELS:
        raise InvalidParameter(f"kernel: expected 'auto', 'numba' or 'numpy', got {kernel!r}")
    if kernel == 'auto':
        kernel = 'numba' if compiled.AVAILABLE else 'numpy'
    if kernel not in _ENGINES:
        raise InvalidParameter(f'kernel: numba is not available ({compiled.IMPORT_ERROR})')
    return _ENGINES[kernel]
