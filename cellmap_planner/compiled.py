"""Old module path of the compiled engine, kept for one release (see ``engine.compiled``)."""

from .engine.compiled import AVAILABLE, IMPORT_ERROR, warmup

__all__ = ['AVAILABLE', 'IMPORT_ERROR', 'warmup']
