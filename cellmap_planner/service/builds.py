"""
The service's builds: a job's database from the cache or built, the numba warm-up, the thread.

:class:`DatabaseBuilder` obtains the database of a
:class:`~cellmap_planner.service.planning.Job` (from the on-disk cache when
it holds it, else repaired from the served database or built);
:class:`KernelWarmup` compiles the numba kernels
in a child process while the numpy kernels build, so that a stop never
waits for a compile; :class:`BuildWorker` is the thread that takes jobs
from the :class:`~cellmap_planner.service.planning.PlanningService` and
hands their databases back.  All of it computes only (no ROS).
"""

import collections
from dataclasses import dataclass
import importlib.util
import subprocess
import sys
import tempfile
import threading
import time
import traceback

import numpy as np

from .planning import Event
from ..database import build_database, database_fingerprint
from ..engine import get_engine, repair
from ..errors import DatabaseTooLarge, PlannerError
from ..graph import GridGraph
from ..grid import validate_problem

__all__ = ['BuildResult', 'BuildWorker', 'DatabaseBuilder', 'KernelWarmup', 'precompile']


@dataclass(frozen=True, eq=False)
class BuildResult:
    """A database a builder obtained, where from (build, repair or cache), how long it took [s]."""

    db: object
    source: str
    seconds: float


class DatabaseBuilder:
    """
    Obtain the database of a job: from the cache when it holds it, else built.

    ``kernel`` (``'numba'`` or ``'numpy'``) may change between builds (the
    warm-up switches it to numba once the kernels are compiled).  ``cache``
    is a :class:`~cellmap_planner.store.db_cache.DatabaseCache` or None;
    ``threads`` the threads a build may use; ``epsilon`` > 0 builds
    approximate databases (see :func:`~cellmap_planner.database.build_database`);
    ``repair``: repair the served database when the job's map geometry is
    its (:meth:`~cellmap_planner.service.planning.PlanningService.repair_base`)
    and it has one cost layer; the core falls back to a full build by itself
    (``last_repair`` is the report of the latest attempt).
    """

    def __init__(self, service, straight=10, diagonal=14, method='label_setting',
                 max_labels=20_000_000, kernel='numpy', cache=None, threads=1, max_bytes=None,
                 epsilon=0.0, repair=True):
        self.service = service
        self.repair = repair
        self.last_repair = None
        #: CPU time of every repair attempt so far (the attempts of full builds included).
        self.repair_cpu_seconds = 0.0
        self.epsilon = epsilon
        self.straight, self.diagonal = straight, diagonal
        self.method = method
        self.max_labels = max_labels
        self.max_bytes = max_bytes
        self.threads = threads
        self.kernel = kernel
        self.cache = cache
        self.counters = collections.Counter()
        self.cache_bytes = cache.total_bytes() if cache is not None else 0

    def obtain(self, job):
        """Return a :class:`BuildResult`; raise BuildCancelled, DatabaseTooLarge..."""
        comp = job.composition
        t0 = time.perf_counter()
        goals = list(comp.goals)
        if self.cache is not None:
            found = self._lookup(comp, goals)
            if found is not None:
                return BuildResult(found, 'cache', time.perf_counter() - t0)
        # Two objectives only: with more, a costmap box changes a third of the labels, a
        # repair costs about a build, and its kernel takes a minute to compile cold.
        previous = (self.service.repair_base(job) if self.repair and self.service is not None
                    and comp.costs.shape[0] == 1 else None)
        db = build_database(comp.free, comp.costs, goals, straight=self.straight,
                            diagonal=self.diagonal, method=self.method,
                            max_labels=self.max_labels, max_bytes=self.max_bytes,
                            cancel=job.cancelled, progress=job.progress, kernel=self.kernel,
                            threads=self.threads, epsilon=self.epsilon, previous=previous)
        db.fingerprint      # computed (and kept) here, in the worker
        if db.repair is not None:
            self.last_repair = db.repair
            self.repair_cpu_seconds += db.repair.cpu_seconds
            if not db.repair.repaired:
                self.counters['repair_fallbacks'] += 1
        source = 'repair' if db.repaired_from is not None else 'build'
        return BuildResult(db, source, time.perf_counter() - t0)

    def _lookup(self, comp, goals):
        fingerprint = database_fingerprint(comp.free, comp.costs, goals, self.straight,
                                           self.diagonal, self.epsilon)
        self.cache.kernel = self.kernel
        try:
            found = self.cache.load(fingerprint, max_labels=self.max_labels,
                                    max_bytes=self.max_bytes)
        except DatabaseTooLarge:
            raise       # as a build over max_labels would
        except Exception as exc:  # a cache that fails must not stop the build
            self.service.report(Event('cache', f'cache: {type(exc).__name__}: {exc} '
                                      '(building instead)', 'warn', exc))
            return None
        if found.rejected is not None:
            self.counters['cache_rejected'] += 1
            self.cache_bytes = self.cache.total_bytes()
            self.service.report(Event('cache', f'cache: {type(found.rejected).__name__}: '
                                      f'{found.rejected} (rebuilding it)', 'warn',
                                      found.rejected))
        return found.database

    def save(self, db):
        """Save a database just built to the cache (when there is one)."""
        if self.cache is None:
            return
        try:
            stored = self.cache.store(db)
        except PlannerError as exc:
            self.service.report(Event('cache', f'cache: {type(exc).__name__}: {exc} (the '
                                      'database is served, not saved)', 'warn', exc))
            return
        self.cache_bytes = self.cache.total_bytes()
        if stored.path is None:
            self.counters['cache_skipped'] += 1
            self.service.report(Event('cache', f'database not saved: {db.num_labels} labels '
                                      'do not fit in database_cache_max_mb', 'info'))
            return
        self.counters['cache_saves'] += 1
        self.counters['cache_evicted'] += len(stored.evicted)
        self.service.report(Event('cache', f'database saved: {stored.path} '
                                  f'({stored.nbytes / 2 ** 20:.2f} MiB in {stored.seconds:.3f} '
                                  f's, {len(stored.evicted)} older files removed)'))


def precompile(num_costs):
    """
    Compile (or load from numba's disk cache) what a node's builds and queries need.

    Only the kernels of ``num_costs`` cost layers with 32-bit label values
    (what maps of 0..100 costs use) on a tiny grid, exact and epsilon (the
    epsilon hint of a refused build runs the latter), and with one cost layer
    the repair's (the builder repairs two-objective databases only): a fraction of
    :func:`cellmap_planner.engine.compiled.warmup` and
    :func:`~cellmap_planner.engine.repair.warmup`, which compile every variant.
    Returns the seconds it took.
    """
    t0 = time.perf_counter()
    free = np.ones((4, 5), dtype=bool)
    base = np.arange(20).reshape(4, 5) % 3
    costs = np.stack([(base + k) % 3 for k in range(max(1, int(num_costs)))])
    db = build_database(free, costs, [(0, 4)], kernel='numba')
    db.query([(3, 0), (2, 0)])
    # The epsilon build and its walks: the node's epsilon parameter, and the probes that
    # find the least epsilon a refused build would fit with.
    build_database(free, costs, [(0, 4)], kernel='numba', epsilon=0.05).query([(3, 0)])
    # The flood of the early estimate of a budgeted build (it runs when one is refused).
    get_engine('numba').reachable(GridGraph(validate_problem(free, costs, [(0, 4)])))
    if int(num_costs) == 1:
        repair.warmup(scales=(1,), layers=(1,))
    return time.perf_counter() - t0


_PRECOMPILE = ('import sys; from cellmap_planner.service.builds import precompile; '
               'print(precompile(int(sys.argv[1])))')


class KernelWarmup:
    """
    Compile the numba kernels in a child process, so that a stop never waits for it.

    ``start()`` runs :func:`precompile` in a child (the compiled kernels land
    in numba's disk cache); :meth:`load` then loads them here (a fraction of a
    second, unless the cache could not be written).  Builds use the numpy
    kernels meanwhile.  :meth:`stop` kills the child at once.
    ``state``: ``compiling``, ``compiled`` (ready to load), ``loaded``,
    ``unavailable`` (no numba: ``detail`` says why) or ``failed``.
    """

    def __init__(self, num_costs, env=None):
        self.num_costs = num_costs
        # Looked up, not imported: numba is imported here only once the child compiled.
        found = importlib.util.find_spec('numba') is not None
        self.state = 'idle' if found else 'unavailable'
        self.detail = '' if found else 'numba is not installed (pip install numba)'
        self.seconds = None         # wall-clock seconds of the compile and load
        self._env = env
        self._child = None
        self._log = None
        self._t0 = None
        self._lock = threading.Lock()

    def start(self):
        """Start the child (nothing without numba)."""
        if self.state != 'idle':
            return
        self._t0 = time.monotonic()
        self._log = tempfile.TemporaryFile()
        try:
            self._child = subprocess.Popen(
                [sys.executable, '-c', _PRECOMPILE, str(self.num_costs)],
                stdin=subprocess.DEVNULL, stdout=self._log, stderr=subprocess.STDOUT,
                env=self._env)
        except OSError as exc:
            self.state, self.detail = 'failed', f'{type(exc).__name__}: {exc}'
            return
        self.state = 'compiling'

    def poll(self):
        """Update ``state`` from the child; return it."""
        with self._lock:
            if self.state == 'compiling' and self._child.poll() is not None:
                if self._child.returncode == 0:
                    self.state = 'compiled'
                else:
                    self._log.seek(0)
                    lines = self._log.read().decode(errors='replace').strip().splitlines()
                    self.state = 'failed'
                    self.detail = (f'the compile exited with {self._child.returncode}: '
                                   + (lines[-1] if lines else 'no output'))
                self._log.close()
            return self.state

    def load(self):
        """Load the compiled kernels into this process; return True when numba is usable."""
        if self.poll() != 'compiled':
            return self.state == 'loaded'
        try:
            precompile(self.num_costs)
        except Exception as exc:  # a broken numba installation: the numpy kernels still work
            self.state, self.detail = 'failed', f'{type(exc).__name__}: {exc}'
            return False
        self.seconds = time.monotonic() - self._t0
        self.state = 'loaded'
        return True

    def stop(self):
        """Kill the child if it still compiles."""
        with self._lock:
            child = self._child
            if child is not None and child.poll() is None:
                child.kill()
                try:
                    child.wait(1.0)
                except subprocess.TimeoutExpired:
                    pass
                if self.state == 'compiling':
                    self.state, self.detail = 'failed', 'stopped'


class BuildWorker:
    """
    The thread that builds: takes jobs from the service, obtains their databases.

    With a :class:`KernelWarmup`, it switches the builder to the numba kernels
    once they are compiled, between two builds.  The thread is a daemon and
    computes only (no ROS calls): :meth:`stop` cancels the running build and
    waits for the thread at most ``timeout`` seconds.
    """

    def __init__(self, service, builder, warmup=None, on_kernel=None):
        self.service = service
        self.builder = builder
        self.warmup = warmup
        self._on_kernel = on_kernel or (lambda: None)
        self._thread = threading.Thread(target=self._run, name='cellmap_planner_build',
                                        daemon=True)

    def start(self):
        """Start the thread."""
        self._thread.start()
        return self

    def alive(self):
        """Return True while the thread runs."""
        return self._thread.is_alive()

    def stop(self, timeout=1.0):
        """Stop the service's builds and join the thread; return True when it ended."""
        self.service.stop()
        if self.warmup is not None:
            self.warmup.stop()
        if self._thread.ident is not None:
            self._thread.join(timeout)
        return not self._thread.is_alive()

    def _switch_kernel(self):
        w = self.warmup
        if w is None or w.state in ('loaded', 'unavailable', 'failed', 'idle'):
            return
        if w.poll() == 'compiled':
            if w.load():
                self.builder.kernel = 'numba'
            self._on_kernel()
        elif w.state == 'failed':
            self._on_kernel()

    def _run(self):
        while not self.service.stopped:
            self._switch_kernel()
            job = self.service.take_job(timeout=0.2)
            if job is None:
                continue
            try:
                result = self.builder.obtain(job)
            except Exception as exc:
                if not isinstance(exc, PlannerError):
                    exc.trace = traceback.format_exc()
                self.service.finish_job(job, error=exc)
                continue
            self.service.finish_job(job, result.db, source=result.source,
                                    seconds=result.seconds)
            if result.source in ('build', 'repair') and self.builder.cache is not None:
                if self.service.newest_for(job):
                    self.builder.save(result.db)
                else:
                    self.builder.counters['cache_skipped'] += 1
