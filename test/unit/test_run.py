"""
The scripts' runner (``tools/run.py``, not installed): environment, timeout, process group.

Tiny shell and Python children stand in for pytest: they exit with a code,
sleep, ignore SIGTERM or leave a grandchild behind.  Every wait is bounded;
no ROS is started.
"""

import os
from pathlib import Path
import shutil
import signal
import subprocess
import sys
import time

import pytest
import run
from run import (group_members, messages, MODES, Outcome, parse_domain_id, parse_timeout,
                 run_bounded, run_foreground, script_env, shm_cleanup, shm_snapshot,
                 UsageError, worker_args)

ROOT = Path(__file__).resolve().parents[2]


def alive(pid):
    """Return True while ``pid`` is a process that is not a zombie."""
    try:
        with open(f'/proc/{pid}/stat', encoding='utf-8') as stream:
            text = stream.read()
    except OSError:
        return False
    return text[text.rfind(')') + 2:].split()[0] != 'Z'


def wait_for_file(path, seconds=10.0):
    deadline = time.monotonic() + seconds
    while not path.exists() or not path.read_text().strip():
        assert time.monotonic() < deadline, f'{path} was not written within {seconds} s'
        time.sleep(0.02)
    return path.read_text().strip()


# --------------------------------------------------------------------------- settings

def test_script_env_puts_dds_on_loopback_with_the_venv_as_ament_prefix(tmp_path):
    base = {'ROS_STATIC_PEERS': '10.0.0.7', 'ROS_LOCALHOST_ONLY': '1', 'ROS_DOMAIN_ID': '99',
            'ROS_AUTOMATIC_DISCOVERY_RANGE': 'SUBNET', 'RMW_IMPLEMENTATION': 'rmw_cyclonedds_cpp',
            '_ROS_WHEELS_BOOTSTRAP_COMPLETE': '1', 'AMENT_PREFIX_PATH': '/opt/ros/jazzy',
            'HOME': '/home/x'}
    env = script_env(17, tmp_path / 'log', tmp_path / 'venv', base=base)
    assert env['ROS_AUTOMATIC_DISCOVERY_RANGE'] == 'LOCALHOST'
    assert env['ROS_DOMAIN_ID'] == '17'
    assert env['ROS_LOG_DIR'] == str(tmp_path / 'log')
    assert env['RMW_IMPLEMENTATION'] == 'rmw_fastrtps_cpp'
    assert env['AMENT_PREFIX_PATH'] == str(tmp_path / 'venv')
    for gone in ('ROS_STATIC_PEERS', 'ROS_LOCALHOST_ONLY', '_ROS_WHEELS_BOOTSTRAP_COMPLETE'):
        assert gone not in env
    assert env['HOME'] == '/home/x'
    assert base['ROS_DOMAIN_ID'] == '99' and '_ROS_WHEELS_BOOTSTRAP_COMPLETE' in base


def test_parse_domain_id():
    assert parse_domain_id(None) is None
    assert parse_domain_id('') is None
    assert parse_domain_id('0') == 0
    assert parse_domain_id('232') == 232
    for bad in ('233', '-1', 'x', '1.5', ' 5', '5 '):
        with pytest.raises(UsageError, match=rf'CELLMAP_ROS_DOMAIN_ID={bad} is not in 0\.\.232'):
            parse_domain_id(bad)


def test_parse_timeout():
    assert parse_timeout('T', None, 1200, True) == 1200
    assert parse_timeout('T', '7', 1200, True) == 7
    assert parse_timeout('T', '0', 1200, True) == 0
    with pytest.raises(UsageError, match='T=0 is not a number of seconds'):
        parse_timeout('T', '0', 600, False)
    for bad in ('x', '-3', '1.5', '', '10s'):
        with pytest.raises(UsageError, match='is not a number of seconds'):
            parse_timeout('T', bad, 1200, True)


def test_worker_args_one_worker_a_core_unless_the_arguments_choose():
    def workers(args=(), env=None, cpus=2, xdist=True):
        return worker_args(list(args), env or {}, cpus, xdist)

    assert workers() == ['-n', '2']
    assert workers(cpus=64) == ['-n', str(run.MAX_WORKERS)]
    assert workers(cpus=1) == []
    assert workers(['-k', 'database', '-x']) == ['-n', '2']
    assert workers(['-p', 'no:cacheprovider']) == ['-n', '2']
    assert workers(env={'CELLMAP_TEST_WORKERS': '3'}) == ['-n', '3']
    for one in ('0', '1'):
        assert workers(env={'CELLMAP_TEST_WORKERS': one}) == []
    assert workers(xdist=False) == []
    for own in (['-n', '4'], ['-n4'], ['-n=auto'], ['--numprocesses', '3'],
                ['--numprocesses=3'], ['--dist', 'load'], ['--pdb'], ['--trace'],
                ['-p', 'no:xdist'], ['-pno:xdist']):
        assert workers(['-x'] + own) == [], own
    for bad in ('two', '-1', '1.5'):
        with pytest.raises(UsageError, match='CELLMAP_TEST_WORKERS must be a whole number'):
            workers(env={'CELLMAP_TEST_WORKERS': bad})


# --------------------------------------------------------------------------- exit codes

def test_exit_status_passes_through():
    outcome = run_bounded([sys.executable, '-c', 'import sys; sys.exit(3)'], 60)
    assert outcome.returncode == 3
    assert not outcome.timed_out and not outcome.killed and outcome.leftovers == 0
    assert run_bounded(['true'], 60).returncode == 0


def test_death_by_signal_is_128_plus_the_signal():
    outcome = run_bounded(['sh', '-c', 'kill -KILL $$'], 60)
    assert outcome.returncode == 128 + signal.SIGKILL and not outcome.timed_out
    outcome = run_bounded(['sh', '-c', 'kill -TERM $$'], 60)
    assert outcome.returncode == 128 + signal.SIGTERM and not outcome.timed_out


def test_timeout_stops_a_sleeping_child_with_124():
    t0 = time.monotonic()
    outcome = run_bounded(['sleep', '30'], 0.5, grace=20)
    assert outcome.returncode == 124
    assert outcome.timed_out and not outcome.killed
    assert 0.5 <= outcome.seconds < 10 and time.monotonic() - t0 < 10


def test_a_child_ignoring_sigterm_is_killed_after_the_grace_period(tmp_path):
    # The ignored SIGTERM is inherited through exec: sleep ignores it too.
    marker = tmp_path / 'started'
    t0 = time.monotonic()
    outcome = run_bounded(['sh', '-c', f"trap '' TERM; echo $$ > {marker}; exec sleep 30"],
                          1.0, grace=0.5)
    pid = int(marker.read_text())
    assert outcome.returncode == 124
    assert outcome.timed_out and outcome.killed
    assert 1.5 <= outcome.seconds < 10 and time.monotonic() - t0 < 10
    assert not alive(pid)


def test_a_leftover_grandchild_in_the_group_is_killed_at_the_end(tmp_path):
    pidfile = tmp_path / 'grandchild'
    # The grandchild ignores SIGTERM and outlives its parent, which exits at once with 0.
    outcome = run_bounded(['sh', '-c', f"(trap '' TERM; exec sleep 30) & echo $! > {pidfile}"],
                          60)
    grandchild = int(pidfile.read_text())
    assert outcome.returncode == 0 and not outcome.timed_out
    assert outcome.leftovers == 1
    assert not alive(grandchild)


def test_grandchildren_of_a_timed_out_child_are_stopped_too(tmp_path):
    pidfile = tmp_path / 'grandchild'
    outcome = run_bounded(['sh', '-c', f'sleep 30 & echo $! > {pidfile}; wait'], 0.5, grace=5)
    assert outcome.returncode == 124 and outcome.timed_out
    assert not alive(int(pidfile.read_text()))


def test_the_child_runs_in_a_process_group_and_session_of_its_own(tmp_path):
    out = tmp_path / 'ids'
    code = ('import os, sys; open(sys.argv[1], "w").write('
            '" ".join(map(str, (os.getpid(), os.getpgrp(), os.getsid(0)))))')
    assert run_bounded([sys.executable, '-c', code, str(out)], 60).returncode == 0
    pid, pgid, sid = map(int, out.read_text().split())
    assert pid == pgid == sid
    assert pgid != os.getpgrp()


def test_group_members_lists_the_live_processes_of_a_group():
    proc = subprocess.Popen(['sleep', '30'], start_new_session=True)
    try:
        assert group_members(proc.pid) == {proc.pid}
    finally:
        proc.kill()
        proc.wait()
    assert group_members(proc.pid) == set()


def test_sigint_to_the_runner_reaches_the_whole_group(tmp_path):
    ready, got = tmp_path / 'ready', tmp_path / 'got'
    child = (f"trap 'echo INT > {got}; exit 5' INT; echo $$ > {ready}; "
             'while :; do sleep 0.05; done')
    runner = (f'import sys; sys.path.insert(0, {str(ROOT / "tools")!r}); '
              'from run import run_bounded; '
              f'print(run_bounded(["sh", "-c", {child!r}], 60).returncode)')
    proc = subprocess.Popen([sys.executable, '-c', runner], cwd=ROOT, stdout=subprocess.PIPE,
                            text=True)
    try:
        wait_for_file(ready)
        proc.send_signal(signal.SIGINT)
        out, _ = proc.communicate(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert proc.returncode == 0
    assert out.strip() == '5'
    assert got.read_text().strip() == 'INT'


def test_run_foreground_returns_the_status():
    assert run_foreground([sys.executable, '-c', 'import sys; sys.exit(7)']) == 7
    assert run_foreground(['sh', '-c', 'kill -TERM $$']) == 128 + signal.SIGTERM


def test_messages_say_how_the_run_ended():
    tests, demo = MODES['tests'], MODES['demo']
    assert messages(tests, Outcome(0), 1200, '/tmp/L') == []
    assert messages(tests, Outcome(0, leftovers=2), 1200, '/tmp/L') == [
        'killed 2 process(es) the tests left running']
    assert messages(tests, Outcome(1), 1200, '/tmp/L') == [
        'tests failed (exit 1); ROS logs kept in /tmp/L']
    assert messages(demo, Outcome(3), 600, '/tmp/L') == [
        'the demo failed (exit 3); ROS logs kept in /tmp/L']
    assert messages(tests, Outcome(124, timed_out=True), 1200, '/tmp/L') == [
        'error: the tests did not finish within 1200 s (CELLMAP_TEST_TIMEOUT); ROS logs kept '
        'in /tmp/L']
    assert messages(demo, Outcome(124, timed_out=True, killed=True, leftovers=1), 600, '/tmp/L',
                    grace=30.0) == [
        'killed 1 process(es) the demo left running',
        'error: the demo did not finish within 600 s (CELLMAP_DEMO_TIMEOUT); it did not stop '
        'within 30 s of SIGTERM and was killed; ROS logs kept in /tmp/L']
    assert messages(tests, Outcome(137), 1200, '/tmp/L') == [
        'error: pytest was killed (SIGKILL: out of memory?); ROS logs kept in /tmp/L']


# --------------------------------------------------------------------------- /dev/shm

def test_shm_cleanup_removes_only_new_unused_fast_dds_files(tmp_path):
    old = tmp_path / 'fastrtps_old'
    old.write_bytes(b'x')
    before = shm_snapshot(tmp_path)
    assert before == {str(old)}
    unused = tmp_path / 'fastrtps_port7400'
    sem = tmp_path / 'sem.fastrtps_port7400_mutex'
    held = tmp_path / 'fastrtps_held'
    other = tmp_path / 'not_dds'
    for path in (unused, sem, held, other):
        path.write_bytes(b'x')
    with open(held, 'rb'):
        assert shm_cleanup(before, tmp_path) == 2
    left = sorted(p.name for p in tmp_path.iterdir())
    assert left == ['fastrtps_held', 'fastrtps_old', 'not_dds']
    assert shm_cleanup(before, tmp_path) == 1       # no longer open
    assert shm_cleanup(shm_snapshot(tmp_path), tmp_path) == 0


# --------------------------------------------------------------------------- main

@pytest.fixture
def runner_env(monkeypatch, tmp_path):
    """Run :func:`run.main` with a private /dev/shm and a timeout of a minute."""
    monkeypatch.setattr(run, 'SHM_DIR', str(tmp_path))
    monkeypatch.setenv('CELLMAP_TEST_TIMEOUT', '60')
    monkeypatch.delenv('CELLMAP_ROS_DOMAIN_ID', raising=False)


def log_dir_of(err):
    line = next(line for line in err.splitlines() if 'ROS_DOMAIN_ID=' in line)
    assert line.startswith('[run_tests.sh] ROS_DOMAIN_ID=') and line.endswith('timeout 60 s')
    return Path(line.split('ROS logs in ')[1].split(',')[0])


def test_main_runs_pytest_and_removes_the_log_dir_after_a_success(runner_env, monkeypatch,
                                                                  capfd):
    monkeypatch.setenv('CELLMAP_TEST_WORKERS', '2')
    assert run.main(['tests', '--', '--version']) == 0
    out, err = capfd.readouterr()
    assert 'pytest' in out + err
    assert not log_dir_of(err).exists()
    said = '[run_tests.sh] pytest on 2 workers' in err
    assert said == (worker_args([], {'CELLMAP_TEST_WORKERS': '2'}) != [])


def test_main_keeps_the_log_dir_and_the_status_of_a_failure(runner_env, capfd):
    code = run.main(['tests', '--', '--no-such-option'])
    _, err = capfd.readouterr()
    log_dir = log_dir_of(err)
    try:
        assert code == 4
        assert f'[run_tests.sh] tests failed (exit 4); ROS logs kept in {log_dir}' in err
        assert log_dir.is_dir()
    finally:
        shutil.rmtree(log_dir, ignore_errors=True)


def test_main_refuses_bad_settings(runner_env, monkeypatch, capsys):
    monkeypatch.setenv('CELLMAP_TEST_TIMEOUT', 'soon')
    assert run.main(['tests']) == 1
    assert '[run_tests.sh] error: CELLMAP_TEST_TIMEOUT=soon is not a number of seconds' in \
        capsys.readouterr().err
    monkeypatch.setenv('CELLMAP_DEMO_TIMEOUT', '0')
    assert run.main(['demo']) == 1
    assert '[run_demo.sh] error: CELLMAP_DEMO_TIMEOUT=0 is not a number of seconds' in \
        capsys.readouterr().err
    monkeypatch.setenv('CELLMAP_TEST_TIMEOUT', '60')
    monkeypatch.setenv('CELLMAP_ROS_DOMAIN_ID', '300')
    assert run.main(['tests']) == 1
    assert 'error: CELLMAP_ROS_DOMAIN_ID=300 is not in 0..232' in capsys.readouterr().err
    monkeypatch.delenv('CELLMAP_ROS_DOMAIN_ID')
    monkeypatch.setenv('CELLMAP_TEST_WORKERS', 'many')
    assert run.main(['tests']) == 1
    assert 'error: CELLMAP_TEST_WORKERS must be a whole number' in capsys.readouterr().err
    assert run.main(['nonsense']) == 2
    assert 'usage:' in capsys.readouterr().err


def test_the_scripts_run_it_as_a_script_in_isolated_mode():
    # run_tests.sh and run_demo.sh: `python -I tools/run.py MODE -- ARGS`; the runner must
    # need nothing but the installed package and the standard library.
    env = {k: v for k, v in os.environ.items() if not k.startswith('PYTHON')}
    proc = subprocess.run([sys.executable, '-I', str(ROOT / 'tools' / 'run.py'), 'nonsense'],
                          cwd='/', env=env, capture_output=True, text=True, timeout=60)
    assert proc.returncode == 2, proc.stderr
    assert 'usage: python tools/run.py {tests,demo}' in proc.stderr
    assert '-I "$CELLMAP_ROOT/tools/run.py"' in (ROOT / 'run_tests.sh').read_text()
