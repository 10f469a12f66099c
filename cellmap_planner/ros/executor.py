"""
How the node's process runs its callbacks: the executor of ``main``.

* :class:`CallbackPool`: the executor of :func:`cellmap_planner.ros.node.main`,
  callbacks in a pool of threads that :meth:`CallbackPool.join` waits for;
* :class:`LatestOnly`: a thread that works on the newest item handed to it
  (the node publishes its ``pareto_set`` grids so, apart from the answers).

(The allocator tuning of ``main`` is :func:`cellmap_planner.memory.fix_mmap_threshold`.)
"""

from concurrent.futures import ThreadPoolExecutor, wait as wait_futures
import sys
import threading
import traceback

from rclpy.executors import (Executor, ExternalShutdownException, ShutdownException,
                             TimeoutException)

__all__ = ['CallbackPool', 'LatestOnly']


class CallbackPool(Executor):
    """
    Run callbacks in a pool of threads that :meth:`join` waits for.

    What rclpy's MultiThreadedExecutor does, with one difference: in rclpy
    7 its ``shutdown()`` does not wait for the callbacks it started and
    never stops its pool, so a callback (and the message take or service
    response around it) could still run while the node is destroyed.
    Exceptions of callbacks are printed, never raised into the spin loop.
    """

    def __init__(self, num_threads=3, *, context=None):
        super().__init__(context=context)
        self._pool = ThreadPoolExecutor(num_threads, thread_name_prefix='cellmap_planner_cb')
        self._running = set()
        self._running_lock = threading.Lock()

    def spin_once(self, timeout_sec=None):
        """Wait up to ``timeout_sec`` for one ready callback and start it in the pool."""
        try:
            handler, _, _ = self.wait_for_ready_callbacks(timeout_sec=timeout_sec)
        except (ExternalShutdownException, ShutdownException, TimeoutException):
            return
        except Exception:
            # A signal shut the context down under the wait (rclpy then fails to create its
            # timeout timer): that is a stop, not an error.
            if self.context.ok():
                raise
            return
        future = self._pool.submit(self._run, handler)
        with self._running_lock:
            self._running.add(future)
        future.add_done_callback(self._forget)

    @staticmethod
    def _run(handler):
        handler()
        if handler.done() and handler.exception() is not None:
            exc = handler.exception()
            traceback.print_exception(type(exc), exc, exc.__traceback__, file=sys.stderr)

    def _forget(self, future):
        with self._running_lock:
            self._running.discard(future)

    def join(self, timeout):
        """Wait up to ``timeout`` seconds for running callbacks; stop the pool; return True."""
        with self._running_lock:
            running = list(self._running)
        _, late = wait_futures(running, timeout)
        # Idle threads end at once; a callback still running is not waited for again.
        self._pool.shutdown(wait=not late, cancel_futures=True)
        return not late


class LatestOnly:
    """
    A thread that calls ``job(item)`` on the newest item handed to it by :meth:`put`.

    An item handed over while the job runs waits; a newer one replaces it
    (:attr:`dropped` counts those).  So a slow job (a large message to a slow
    subscriber) never holds up whoever hands items over, and what it
    finally does is about the newest item.  Exceptions of ``job`` are
    printed, never raised.
    """

    def __init__(self, job, name):
        self._job = job
        self._cond = threading.Condition()
        self._item = None
        self._has_item = False
        self._stopped = False
        self.done = 0
        self.dropped = 0
        self._thread = threading.Thread(target=self._run, name=name, daemon=True)

    def start(self):
        """Start the thread."""
        self._thread.start()
        return self

    def put(self, item):
        """Hand ``item`` over (replacing one not yet taken); never blocks on the job."""
        with self._cond:
            if self._stopped:
                return
            self.dropped += self._has_item
            self._item, self._has_item = item, True
            self._cond.notify()

    def stop(self, timeout):
        """Stop taking items and wait up to ``timeout`` s for the job; return True if ended."""
        with self._cond:
            self._stopped = True
            self._item, self._has_item = None, False
            self._cond.notify()
        if self._thread.ident is not None:
            self._thread.join(timeout)
        return not self._thread.is_alive()

    def _run(self):
        while True:
            with self._cond:
                while not self._has_item and not self._stopped:
                    self._cond.wait()
                if self._stopped:
                    return
                item, self._item, self._has_item = self._item, None, False
            try:
                self._job(item)
                self.done += 1
            except Exception:
                traceback.print_exc(file=sys.stderr)
