"""Old module path of the compiled kernels' drivers, kept for one release (see ``engine``)."""

from .engine.compiled import AVAILABLE, IMPORT_ERROR, warmup  # noqa: F401
