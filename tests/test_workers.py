import os
import time

from o3d_building.city.workers import WorkerPool


def square_or_stall(payload):
    """A stand-in job (module-level, so that the spawned workers can import it)."""
    if payload == "hang":
        time.sleep(3600)
    if payload == "crash":
        os._exit(3)  # the process dies, as from a segfault in a C extension
    return payload * payload


def lost(payload, status, message, seconds):
    return (status, message, seconds)


def test_a_stuck_and_a_dead_job_are_reported_and_their_workers_replaced():
    done = {}
    start = time.monotonic()
    with WorkerPool(2, 3.0, square_or_stall, lost) as pool:
        pool.run(list(enumerate([2, "hang", 3, "crash", 4, 5])), done.__setitem__)
    assert time.monotonic() - start < 60
    assert [done[k] for k in (0, 2, 4, 5)] == [4, 9, 16, 25]  # the others ran on replaced workers
    status, message, seconds = done[1]
    assert status == "timeout" and "time limit of 3 s" in message and seconds >= 3.0
    status, message, _ = done[3]
    assert status == "crashed" and "exit code 3" in message


def test_a_worker_that_cannot_start_raises_a_typed_error_and_does_not_hang(tmp_path, monkeypatch):
    """A job function whose module does not import in a worker (as Open3D without its system
    libraries) ends the run with `WorkerStartError`, instead of every job reported crashed, and
    leaves no queue that holds the process at its exit."""
    import subprocess
    import sys

    import pytest

    from o3d_building.errors import WorkerStartError

    (tmp_path / "parent_only.py").write_text(
        "import os\n"
        "if os.environ.get('O3DB_BROKEN_WORKER'):\n"
        "    raise ImportError('no such library in a worker')\n"
        "def job(payload):\n"
        "    return payload\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    import parent_only

    monkeypatch.setenv("O3DB_BROKEN_WORKER", "1")  # the workers inherit it, this process has imported
    with pytest.raises(WorkerStartError, match="before it could take a job"):
        with WorkerPool(2, 5.0, parent_only.job, lost) as pool:
            pool.run(list(enumerate([b"x" * 10**6] * 4)), {}.__setitem__)
    # The same in a fresh interpreter, which must then exit (a payload left in a dead worker's
    # queue used to hold it at its exit forever).
    script = ("import sys; sys.path[:0] = [%r, %r]\n"
              "from o3d_building.city.workers import WorkerPool\n"
              "from test_workers import lost\n"
              "import parent_only, os\n"
              "os.environ['O3DB_BROKEN_WORKER'] = '1'\n"
              "if __name__ == '__main__':\n"
              "    try:\n"
              "        with WorkerPool(1, 5.0, parent_only.job, lost) as pool:\n"
              "            pool.run(list(enumerate([b'x' * 10**6] * 3)), {}.__setitem__)\n"
              "    except Exception as error:\n"
              "        print(type(error).__name__)\n") % (str(tmp_path), os.path.dirname(__file__))
    monkeypatch.delenv("O3DB_BROKEN_WORKER")
    out = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=120)
    assert out.stdout.strip() == "WorkerStartError", out.stderr[-2000:]


def test_no_limit_runs_every_job():
    done = {}
    with WorkerPool(1, None, square_or_stall, lost) as pool:
        pool.run(list(enumerate(range(5))), done.__setitem__)
    assert done == {k: k * k for k in range(5)}


def test_on_dask_a_stuck_job_is_reported_and_its_worker_restarted():
    import pytest

    pytest.importorskip("distributed", reason="the dask extra is not installed")
    from o3d_building.city.workers import run_on_dask

    start = time.monotonic()
    done = dict(run_on_dask(square_or_stall, enumerate([2, "hang", 3, 4]), workers=1, time_limit=3.0, lost=lost))
    assert time.monotonic() - start < 120
    assert [done[k] for k in (0, 2, 3)] == [4, 9, 16]  # run before the stuck one, or on the restarted worker
    status, message, seconds = done[1]
    assert status == "timeout" and "time limit of 3 s" in message and seconds >= 3.0
    # Without a limit the same jobs (less the stuck one) all run.
    assert dict(run_on_dask(square_or_stall, enumerate([2, 3]), workers=1)) == {0: 4, 1: 9}
