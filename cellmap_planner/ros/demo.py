"""
The demo: the planner node on the built-in demo world, and a client that asks it.

``python -m cellmap_planner.ros.demo`` (what ``./run_demo.sh`` runs):

1. puts DDS on loopback (``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST``) in a ROS
   domain of its own and sends ROS logs to a folder of its own;
2. starts ``planner_node`` (the installed console script, else
   ``python -m cellmap_planner.ros.node``) on the built-in demo world
   (``map_yaml: demo``: the node's default is to wait for a map topic), its
   output going to ``OUT/planner_node.log``;
3. runs the demo client (:mod:`cellmap_planner.ros.demo_client`), which prints the
   Pareto front received over ROS and writes the pictures into ``OUT``;
4. always stops the node (SIGINT, then SIGTERM, then SIGKILL).

The ROS domain: ``--domain-id``, else ``CELLMAP_ROS_DOMAIN_ID``, else the one
an enclosing script (``run_demo.sh``) already put on loopback, else a free
id in 1..100 claimed with the lock files ``run_tests.sh`` uses.
"""

import argparse
import os
from pathlib import Path
import signal
import subprocess
import sys
import time

from .loopback import claim_domain_id, ros_env

__all__ = ['NODE_ARGS', 'main']

#: Arguments of the node: the demo world is opt-in (by default the node waits for a map).
NODE_ARGS = ['--ros-args', '-p', 'map_yaml:=demo']

_PACKAGE_PARENT = Path(__file__).resolve().parents[2]


def _domain(args):
    if args.domain_id is not None:
        return args.domain_id, None
    forced = os.environ.get('CELLMAP_ROS_DOMAIN_ID')
    if forced:
        return int(forced), None
    inherited = os.environ.get('ROS_DOMAIN_ID')
    if inherited and os.environ.get('ROS_AUTOMATIC_DISCOVERY_RANGE') == 'LOCALHOST':
        return int(inherited), None
    try:
        claim = claim_domain_id()
    except RuntimeError as exc:
        raise SystemExit(f'demo: {exc}') from None
    return claim.domain_id, claim


def _command(script, module):
    """Return the argv of an installed console script of this Python, or ``python -m``."""
    exe = Path(sys.executable).parent / script
    if exe.is_file() and os.access(exe, os.X_OK):
        return [str(exe)]
    return [sys.executable, '-m', module]


def _prepend(entry, path_list):
    """Return ``entry`` + the ``os.pathsep`` list ``path_list`` without duplicates."""
    rest = [p for p in path_list.split(os.pathsep) if p and p != entry]
    return os.pathsep.join([entry] + rest)


def _default_sigint():
    signal.signal(signal.SIGINT, signal.SIG_DFL)


def _stop(proc, timeout=10.0):
    """Stop a child: SIGINT, then SIGTERM, then SIGKILL; return its exit code."""
    for sig, wait in ((signal.SIGINT, timeout), (signal.SIGTERM, 5.0), (signal.SIGKILL, 5.0)):
        if proc.poll() is not None:
            break
        proc.send_signal(sig)
        try:
            proc.wait(wait)
        except subprocess.TimeoutExpired:
            continue
    return proc.poll()


def _tail(path, lines=30):
    try:
        return '\n'.join(Path(path).read_text(errors='replace').splitlines()[-lines:])
    except OSError:
        return '(no log)'


def parse_args(argv=None):
    """Parse the demo's command line."""
    parser = argparse.ArgumentParser(
        prog='python -m cellmap_planner.ros.demo',
        description='Start the cellmap_planner node on the built-in demo world and ask it for '
                    'every Pareto-optimal route from a start.')
    parser.add_argument('--out', default='out',
                        help='folder for the pictures and the node log (default ./out)')
    parser.add_argument('--start', default=None, metavar='X,Y',
                        help="start [m] in the map frame (default: the demo world's start)")
    parser.add_argument('--timeout', type=float, default=120.0,
                        help='seconds the client waits for the node and its answer '
                             '(default 120)')
    parser.add_argument('--domain-id', type=int, default=None,
                        help='ROS domain id (default: a free one)')
    args = parser.parse_args(argv)
    if args.domain_id is not None and not 0 <= args.domain_id <= 232:
        parser.error(f'--domain-id: expected 0..232, got {args.domain_id}')
    return args


def main(argv=None):
    """Run the demo; return the exit code of the client (1 if the node failed)."""
    args = parse_args(argv)
    out = Path(args.out).resolve()
    out.mkdir(parents=True, exist_ok=True)
    domain_id, lock = _domain(args)
    env = ros_env(domain_id, os.environ.get('ROS_LOG_DIR') or out / 'ros_log')
    node_cmd = _command('planner_node', 'cellmap_planner.ros.node')
    client_cmd = _command('demo_client', 'cellmap_planner.ros.demo_client')
    installed = len(node_cmd) == 1 and len(client_cmd) == 1
    node_cmd += NODE_ARGS
    if not installed:
        # Not installed: run from the source tree.
        env['PYTHONPATH'] = _prepend(str(_PACKAGE_PARENT), env.get('PYTHONPATH', ''))
    else:
        # Installed by pip: the package's share/ (config, demo world) is under sys.prefix.
        env['AMENT_PREFIX_PATH'] = _prepend(sys.prefix, env.get('AMENT_PREFIX_PATH', ''))
    client_cmd += ['--out', str(out), '--timeout', str(args.timeout), '--get-plan']
    if args.start:
        client_cmd += ['--start', args.start]
    node_log = out / 'planner_node.log'
    print(f'demo: ROS_DOMAIN_ID={domain_id} on loopback; starting the planner node on the '
          f'built-in demo world (log: {node_log})', flush=True)
    node = client = None
    code = 1
    try:
        with open(node_log, 'wb') as log:
            node = subprocess.Popen(node_cmd, stdin=subprocess.DEVNULL, stdout=log,
                                    stderr=subprocess.STDOUT, env=env,
                                    preexec_fn=_default_sigint)
        client = subprocess.Popen(client_cmd, stdin=subprocess.DEVNULL, env=env,
                                  preexec_fn=_default_sigint)
        while client.poll() is None:
            if node.poll() is not None:
                print(f'demo: the planner node exited early (code {node.returncode}); the end '
                      f'of its log:\n{_tail(node_log)}', file=sys.stderr)
                _stop(client)
                return 1
            time.sleep(0.1)
        code = client.returncode
        if code == 0:
            print(f'demo: done; pictures and the node log are in {out}')
        else:
            print(f'demo: the client failed (code {code}); the end of the node log:\n'
                  f'{_tail(node_log)}', file=sys.stderr)
        return code
    except KeyboardInterrupt:
        return 130
    finally:
        if client is not None and client.poll() is None:
            _stop(client)
        if node is not None:
            rc = _stop(node)
            if rc not in (0, -signal.SIGINT) and code == 0:
                print(f'demo: note: the planner node exited with code {rc}', file=sys.stderr)
        if lock is not None:
            lock.release()


if __name__ == '__main__':
    sys.exit(main())
