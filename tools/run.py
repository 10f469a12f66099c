"""
The runner of ``./run_tests.sh`` and ``./run_demo.sh``: pytest or the demo on loopback, bounded.

The two scripts only bootstrap ``.venv`` (create it, install
``requirements.txt`` and the package), then hand over to the venv's Python::

    python -I tools/run.py tests -- PYTEST_ARGS...
    python -I tools/run.py demo -- DEMO_ARGS...

which, in the current directory (the checkout):

1. puts DDS on loopback (:func:`script_env`): ``ROS_AUTOMATIC_DISCOVERY_RANGE=
   LOCALHOST``, no ``ROS_STATIC_PEERS`` / ``ROS_LOCALHOST_ONLY``,
   ``RMW_IMPLEMENTATION=rmw_fastrtps_cpp``, ``AMENT_PREFIX_PATH`` = this
   Python's prefix (the venv, where ``share/cellmap_planner`` is installed),
   ``_ROS_WHEELS_BOOTSTRAP_COMPLETE`` removed (the wheels must set up the
   library path of this venv's Python again), ``ROS_LOG_DIR`` in a new
   temporary folder (removed after a success, kept otherwise);
2. takes ``CELLMAP_ROS_DOMAIN_ID`` (0..232) or claims a free ROS domain id in
   1..100 with the lock files of :mod:`cellmap_planner.ros.loopback`; the lock
   is held by this process and passed on to the command, so it lasts as long
   as either;
3. runs the command (``python -m pytest ...`` or ``python -m
   cellmap_planner.ros.demo ...``; pytest on several workers with
   pytest-xdist, see :func:`worker_args`) in a session and process group of its own
   under an outer timeout (:func:`run_bounded`; ``CELLMAP_TEST_TIMEOUT``,
   default 1200 s, ``0``: pytest in the foreground without a timeout, for
   ``--pdb``; ``CELLMAP_DEMO_TIMEOUT``, default 600 s).  SIGINT, SIGTERM and
   SIGHUP received here are passed to the whole group; on timeout the group
   gets SIGTERM, then SIGKILL after a grace period; whatever is left in the
   group when the command ends is killed.  This process stays outside the
   group, so a hang inside DDS (which pytest-timeout cannot interrupt) cannot
   keep it from enforcing the timeout;
4. removes the Fast DDS files the run left in ``/dev/shm`` that no process
   has open or mapped (:func:`shm_snapshot`, :func:`shm_cleanup`);
5. exits with the command's status (128 + N when signal N ended it; 124 on
   timeout), saying what happened on stderr.

ROS-free: it only prepares environments and processes.  It is the checkout's
tooling, not part of the installed package: run as a script (``-I``: the
installed ``cellmap_planner`` and the standard library only, nothing from
the checkout's folders).
"""

from dataclasses import dataclass
import glob
import importlib.util
import os
import re
import shutil
import signal
import subprocess
import sys
import tempfile
import threading
import time

from cellmap_planner.ros.loopback import claim_domain_id, ros_env

__all__ = ['FORWARDED_SIGNALS', 'GRACE', 'MAX_WORKERS', 'MODES', 'Mode', 'Outcome', 'SHM_DIR',
           'UsageError', 'group_members', 'main', 'messages', 'parse_domain_id', 'parse_timeout',
           'run_bounded', 'run_foreground', 'script_env', 'shm_cleanup', 'shm_snapshot',
           'worker_args']

#: Signals passed on to the command's process group.
FORWARDED_SIGNALS = (signal.SIGINT, signal.SIGTERM, signal.SIGHUP)

#: Seconds between SIGTERM on timeout and SIGKILL (as ``timeout --kill-after=30``).
GRACE = 30.0

#: Most pytest-xdist workers of a test run by default (the ROS tests mostly wait on their
#: node processes and DDS, so one worker a core pays; more would only load the machine).
MAX_WORKERS = 4

#: pytest arguments that choose the workers themselves or need one process (a debugger).
_OWN_WORKERS = ('-n', '--numprocesses', '--dist', '--pdb', '--trace')

#: Where Fast DDS keeps its shared-memory files.
SHM_DIR = '/dev/shm'

_SHM_PATTERNS = ('fastrtps_*', 'sem.fastrtps_*')


class UsageError(ValueError):
    """A setting of the runner (an environment variable, the mode) is not valid."""


@dataclass(frozen=True)
class Mode:
    """
    What one script runs, and how its messages name it.

    Attributes
    ----------
    script : str
        Prefix of the messages (``[run_tests.sh] ...``).
    what, program : str
        The run and its program, in messages (``the tests``, ``pytest``).
    failed : str
        Message when it fails; ``{rc}`` is the exit status.
    module : str
        Run as ``python -m module ARGS``.
    timeout_var : str
        Environment variable of the timeout [s].
    default_timeout : int
        Its default.
    allow_zero : bool
        Whether ``0`` (no timeout, in the foreground) is allowed.

    """

    script: str
    what: str
    program: str
    failed: str
    module: str
    timeout_var: str
    default_timeout: int
    allow_zero: bool

    def argv(self, args):
        """Return the command line: this Python running :attr:`module` with ``args``."""
        return [sys.executable, '-m', self.module, *args]


#: The two modes of :func:`main`.
MODES = {
    'tests': Mode('run_tests.sh', 'the tests', 'pytest', 'tests failed (exit {rc})', 'pytest',
                  'CELLMAP_TEST_TIMEOUT', 1200, True),
    'demo': Mode('run_demo.sh', 'the demo', 'the demo', 'the demo failed (exit {rc})',
                 'cellmap_planner.ros.demo', 'CELLMAP_DEMO_TIMEOUT', 600, False),
}


@dataclass(frozen=True)
class Outcome:
    """
    How a command run by :func:`run_bounded` ended.

    Attributes
    ----------
    returncode : int
        As a shell reports it: the exit status, 128 + N when signal N ended
        the command, 124 when it timed out.
    timed_out : bool
        The timeout expired (the group got SIGTERM).
    killed : bool
        After the timeout, the command did not end within the grace period
        and the group got SIGKILL.
    leftovers : int
        Processes still running in the group when the command ended (killed).
    seconds : float
        Wall time from start to end.

    """

    returncode: int
    timed_out: bool = False
    killed: bool = False
    leftovers: int = 0
    seconds: float = 0.0


# --------------------------------------------------------------------------- settings

def parse_domain_id(value):
    """Return the ROS domain id forced by ``value`` (0..232), or None when it is unset/empty."""
    if value is None or value == '':
        return None
    if not re.fullmatch(r'[0-9]+', value) or int(value) > 232:
        raise UsageError(f'CELLMAP_ROS_DOMAIN_ID={value} is not in 0..232')
    return int(value)


def parse_timeout(name, value, default, allow_zero):
    """
    Return the timeout [s] set by environment variable ``name`` (``value``; None: ``default``).

    A whole number of seconds; 0 only when ``allow_zero`` (no timeout).
    """
    if value is None:
        return default
    pattern = r'[0-9]+' if allow_zero else r'[1-9][0-9]*'
    if not re.fullmatch(pattern, value):
        raise UsageError(f'{name}={value} is not a number of seconds')
    return int(value)


def worker_args(args, environ=None, cpus=None, have_xdist=None):
    """
    Return the pytest-xdist arguments to put before pytest's ``args``: ``['-n', 'N']`` or ``[]``.

    ``CELLMAP_TEST_WORKERS`` (in ``environ``, default :data:`os.environ`)
    sets N; ``0`` or ``1`` runs pytest in one process.  By default N is the
    number of cores (``cpus``, default :func:`os.cpu_count`), at most
    :data:`MAX_WORKERS`.  Nothing is added when ``args`` choose the workers or
    need one process (``-n``, ``--numprocesses``, ``--dist``, ``--pdb``,
    ``--trace``, ``-p no:xdist``), or when pytest-xdist is not installed
    (``have_xdist``, default: whether ``xdist`` can be found).

    Raises
    ------
    UsageError
        ``CELLMAP_TEST_WORKERS`` is not a whole number >= 0.

    """
    environ = os.environ if environ is None else environ
    text = environ.get('CELLMAP_TEST_WORKERS', '').strip()
    if text:
        if not re.fullmatch(r'[0-9]+', text):
            raise UsageError(f'CELLMAP_TEST_WORKERS must be a whole number >= 0, not {text!r}')
        workers = int(text)
    else:
        workers = min(cpus or os.cpu_count() or 1, MAX_WORKERS)
    if have_xdist is None:
        have_xdist = importlib.util.find_spec('xdist') is not None
    plugins = [b for a, b in zip(args, args[1:] + ['']) if a == '-p']
    plugins += [a[2:] for a in args if a.startswith('-p') and len(a) > 2]
    own = 'no:xdist' in plugins or any(
        a == o or a.startswith(o + '=') or (o == '-n' and a.startswith(o))
        for a in args for o in _OWN_WORKERS)
    if workers <= 1 or own or not have_xdist:
        return []
    return ['-n', str(workers)]


def script_env(domain_id, log_dir, prefix, base=None):
    """
    Return the environment of the scripts' command: loopback DDS, its domain, the ament prefix.

    ``base`` defaults to ``os.environ``.  On top of
    :func:`cellmap_planner.ros.loopback.ros_env`
    (loopback discovery, domain, log dir, no static peers):
    ``RMW_IMPLEMENTATION=rmw_fastrtps_cpp``, ``AMENT_PREFIX_PATH=prefix`` and
    no ``_ROS_WHEELS_BOOTSTRAP_COMPLETE`` (a value left from another venv's
    Python would skip the wheels' library path set-up).
    """
    env = ros_env(domain_id, log_dir, {'RMW_IMPLEMENTATION': 'rmw_fastrtps_cpp',
                                       'AMENT_PREFIX_PATH': os.fspath(prefix)}, base)
    env.pop('_ROS_WHEELS_BOOTSTRAP_COMPLETE', None)
    return env


# --------------------------------------------------------------------------- /dev/shm

def shm_snapshot(directory=None):
    """Return the set of Fast DDS shared-memory files in ``directory`` (:data:`SHM_DIR`) now."""
    directory = os.fspath(SHM_DIR if directory is None else directory)
    found = set()
    for pattern in _SHM_PATTERNS:
        found.update(glob.glob(os.path.join(directory, pattern)))
    return found


def _files_in_use(directory):
    """Return the paths any process has open or maps in ``directory`` (as /proc shows)."""
    in_use = set()
    for proc in glob.glob('/proc/[0-9]*'):
        try:
            for fd in os.listdir(proc + '/fd'):
                try:
                    in_use.add(os.readlink(proc + '/fd/' + fd))
                except OSError:
                    pass
            with open(proc + '/maps', encoding='utf-8', errors='replace') as maps:
                in_use.update(line.split(None, 5)[-1].strip() for line in maps
                              if directory in line)
        except OSError:
            pass
    return in_use


def shm_cleanup(before, directory=None):
    """
    Remove the Fast DDS files of ``directory`` that are not in ``before`` and no process uses.

    Fast DDS leaves them behind when a process is killed.  ``directory``
    defaults to :data:`SHM_DIR`.  Returns the number of files removed.
    """
    directory = os.fspath(SHM_DIR if directory is None else directory)
    new = shm_snapshot(directory) - set(before)
    if not new:
        return 0
    removed = 0
    for path in sorted(new - _files_in_use(directory)):
        try:
            os.unlink(path)
            removed += 1
        except OSError:
            pass
    return removed


# --------------------------------------------------------------------------- processes

def group_members(pgid):
    """Return the pids of the live (not zombie) processes of process group ``pgid``."""
    members = set()
    for stat in glob.glob('/proc/[0-9]*/stat'):
        try:
            with open(stat, encoding='utf-8', errors='replace') as stream:
                text = stream.read()
        except OSError:
            continue
        # pid (comm) state ppid pgrp ...: comm may hold spaces and parentheses.
        fields = text[text.rfind(')') + 2:].split()
        if len(fields) > 2 and fields[0] != 'Z' and int(fields[2]) == pgid:
            members.add(int(text.split(None, 1)[0]))
    return members


def _killpg(pgid, sig):
    try:
        os.killpg(pgid, sig)
    except (ProcessLookupError, PermissionError):
        pass


def _exited(pid, deadline, poll):
    """
    Wait until child ``pid`` has exited, without reaping it; False if ``deadline`` came first.

    The child stays a zombie, so its pid, which is also the id of its process
    group, cannot be reused while the group's leftovers are killed.
    """
    while True:
        try:
            if os.waitid(os.P_PID, pid, os.WEXITED | os.WNOHANG | os.WNOWAIT) is not None:
                return True
        except ChildProcessError:
            return True
        if deadline is not None:
            left = deadline - time.monotonic()
            if left <= 0:
                return False
            time.sleep(min(poll, left))
        else:
            time.sleep(poll)


def _shell_status(returncode):
    return 128 - returncode if returncode < 0 else returncode


class _Forwarder:
    """Signal handlers that pass SIGINT/SIGTERM/SIGHUP on to a process group (main thread)."""

    def __init__(self, signals):
        self.pgid = None
        self.received = []
        self._old = {}
        if threading.current_thread() is threading.main_thread():
            for sig in signals:
                self._old[sig] = signal.signal(sig, self._handle)

    def _handle(self, signum, frame):
        self.received.append(signum)
        if self.pgid is not None:
            _killpg(self.pgid, signum)

    def attach(self, pgid):
        """Forward to ``pgid`` from now on, and the signals received before it existed."""
        self.pgid = pgid
        for sig in self.received:
            _killpg(pgid, sig)

    def restore(self):
        for sig, handler in self._old.items():
            signal.signal(sig, handler)
        self._old = {}


def run_bounded(argv, timeout, *, grace=GRACE, env=None, cwd=None, pass_fds=(), poll=0.05,
                signals=FORWARDED_SIGNALS):
    """
    Run ``argv`` in a session and process group of its own for at most ``timeout`` seconds.

    Parameters
    ----------
    argv : sequence of str
        The command; it inherits stdin, stdout and stderr.
    timeout : float
        Seconds before the group gets SIGTERM (then SIGKILL after ``grace``).
    grace : float
        Seconds between that SIGTERM and SIGKILL.
    env, cwd : optional
        As for :class:`subprocess.Popen`.
    pass_fds : sequence of int
        File descriptors the command keeps (e.g. a domain lock).
    poll : float
        Seconds between two looks at the command.
    signals : sequence of signal numbers
        Passed on to the whole group while the command runs (only when
        called from the main thread, where Python handles signals).

    Returns
    -------
    Outcome
        The shell-style status, whether it timed out or had to be killed,
        and how many processes it left running in its group (all killed).

    """
    forwarder = _Forwarder(signals)
    t0 = time.monotonic()
    proc = None
    try:
        proc = subprocess.Popen(list(argv), env=env, cwd=cwd, pass_fds=tuple(pass_fds),
                                start_new_session=True)
        pgid = proc.pid
        forwarder.attach(pgid)
        timed_out = killed = False
        if not _exited(proc.pid, t0 + timeout, poll):
            timed_out = True
            _killpg(pgid, signal.SIGTERM)
            if not _exited(proc.pid, time.monotonic() + grace, poll):
                killed = True
                _killpg(pgid, signal.SIGKILL)
                _exited(proc.pid, None, poll)
        leftovers = len(group_members(pgid) - {proc.pid})
        _killpg(pgid, signal.SIGKILL)
        returncode = proc.wait()
    finally:
        forwarder.restore()
        if proc is not None and proc.poll() is None:
            # Only on an error of this function itself: leave nothing behind.
            _killpg(proc.pid, signal.SIGKILL)
            proc.wait()
    _wait_group_gone(pgid, min(5.0, grace + 1.0), poll)
    status = 124 if timed_out else _shell_status(returncode)
    return Outcome(status, timed_out, killed, leftovers, time.monotonic() - t0)


def _wait_group_gone(pgid, seconds, poll):
    """Wait (bounded) until the killed processes of group ``pgid`` are gone."""
    deadline = time.monotonic() + seconds
    while time.monotonic() < deadline and group_members(pgid):
        time.sleep(poll)


def run_foreground(argv, *, env=None, cwd=None, pass_fds=()):
    """
    Run ``argv`` in this process group without a timeout (for ``--pdb``); return its status.

    Ctrl-C reaches the command from the terminal directly, so SIGINT is
    ignored here meanwhile; SIGTERM and SIGHUP are passed on to it.
    """
    proc = subprocess.Popen(list(argv), env=env, cwd=cwd, pass_fds=tuple(pass_fds))
    old = {}
    if threading.current_thread() is threading.main_thread():
        old[signal.SIGINT] = signal.signal(signal.SIGINT, signal.SIG_IGN)
        for sig in (signal.SIGTERM, signal.SIGHUP):
            old[sig] = signal.signal(sig, lambda signum, frame: proc.send_signal(signum))
    try:
        return _shell_status(proc.wait())
    finally:
        for sig, handler in old.items():
            signal.signal(sig, handler)


# --------------------------------------------------------------------------- main

def messages(mode, outcome, timeout, log_dir, grace=GRACE):
    """
    Return the lines that say how a run of ``mode`` ended (none after a clean success).

    ``timeout`` [s] and ``grace`` [s] as the run had them; ``log_dir`` is
    the ROS log folder, kept after a failure.
    """
    rc = outcome.returncode
    lines = []
    if outcome.leftovers:
        lines.append(f'killed {outcome.leftovers} process(es) {mode.what} left running')
    if rc == 0:
        return lines
    kept = f'ROS logs kept in {log_dir}'
    if outcome.timed_out:
        stopped = (f'; it did not stop within {grace:g} s of SIGTERM and was killed'
                   if outcome.killed else '')
        lines.append(f'error: {mode.what} did not finish within {timeout} s '
                     f'({mode.timeout_var}){stopped}; {kept}')
    elif rc == 128 + signal.SIGKILL:
        lines.append(f'error: {mode.program} was killed (SIGKILL: out of memory?); {kept}')
    else:
        lines.append(f'{mode.failed.format(rc=rc)}; {kept}')
    return lines


def main(argv=None):
    """Run ``tests`` or ``demo`` (the first argument) with the arguments after ``--``."""
    argv = list(sys.argv[1:] if argv is None else argv)
    if not argv or argv[0] not in MODES:
        print(f'usage: python tools/run.py {{{",".join(MODES)}}} [-- ARGS...]',
              file=sys.stderr)
        return 2
    mode = MODES[argv[0]]
    args = argv[1:]
    if args[:1] == ['--']:
        args = args[1:]

    def log(text):
        print(f'[{mode.script}] {text}', file=sys.stderr, flush=True)

    try:
        timeout = parse_timeout(mode.timeout_var, os.environ.get(mode.timeout_var),
                                mode.default_timeout, mode.allow_zero)
        workers = worker_args(args) if mode is MODES['tests'] and timeout != 0 else []
        args = workers + args
        domain_id = parse_domain_id(os.environ.get('CELLMAP_ROS_DOMAIN_ID'))
        claim = None
        if domain_id is None:
            try:
                claim = claim_domain_id()
            except RuntimeError as exc:
                raise UsageError(str(exc)) from None
            domain_id = claim.domain_id
    except UsageError as exc:
        log(f'error: {exc}')
        return 1
    if workers:
        log(f'pytest on {workers[1]} workers (pytest-xdist; CELLMAP_TEST_WORKERS=1: one process)')
    log_dir = tempfile.mkdtemp(prefix='cellmap_planner-ros-log.')
    env = script_env(domain_id, log_dir, sys.prefix)
    keep = () if claim is None else (claim.fileno(),)
    before = shm_snapshot()
    try:
        if timeout == 0:
            log(f'ROS_DOMAIN_ID={domain_id}, ROS logs in {log_dir}, no timeout')
            outcome = Outcome(run_foreground(mode.argv(args), env=env, pass_fds=keep))
        else:
            log(f'ROS_DOMAIN_ID={domain_id}, ROS logs in {log_dir}, timeout {timeout} s')
            outcome = run_bounded(mode.argv(args), timeout, env=env, pass_fds=keep)
    finally:
        removed = shm_cleanup(before)
        if removed:
            print(f'[cleanup] removed {removed} Fast DDS shared-memory files left in /dev/shm',
                  file=sys.stderr, flush=True)
        if claim is not None:
            claim.release()
    for line in messages(mode, outcome, timeout, log_dir):
        log(line)
    if outcome.returncode == 0:
        shutil.rmtree(log_dir, ignore_errors=True)
    return outcome.returncode


if __name__ == '__main__':
    sys.exit(main())
