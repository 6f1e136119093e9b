"""Evaluating candidates: executors, failures and timeouts, the JSON-lines run log.

An executor evaluates one generation's candidates and yields each result as it
completes; the caller logs it at once and then consumes the results in
candidate order, so the optimiser's path does not depend on which executor ran
the evaluations or in which order they finished.

Executors: `SerialExecutor` (in this process), `ProcessExecutor` (a local
process pool, the default of the CLI) and `DaskExecutor` (a
`dask.distributed.Client`, to go past one machine). `dask` is imported only
when a `DaskExecutor` is made.

A failure of the objective is a result (`EvalResult`, status `"failed"`), logged
and ranked last. A failure of the executor (a lost scheduler, an objective
that does not pickle, a pool that cannot start) is not the design's: it raises
`ExecutorError`, nothing of it is logged, and `--resume` evaluates those
candidates again once the workers are sound. A worker process that dies (a
native crash, the OOM killer) takes the evaluations beside it down too: the
local pool marks them all broken, and Dask gives up on every task its worker
held once it has lost `distributed.scheduler.allowed-failures` + 1 workers
under it (`KilledWorker`). Both executors then evaluate each of those again
alone, and one that kills its worker as well is the design's failure, status
`"crashed"` (without it, such a design ended the run on every resume).
"""

from __future__ import annotations

import concurrent.futures
import json
import math
import multiprocessing
import os
import pickle
import select
import threading
import time
from collections.abc import Callable, Iterator, Mapping, Sequence
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass
from pathlib import Path

import numpy as np

LOG_VERSION = 1

OK, FAILED, TIMEOUT, CRASHED = "ok", "failed", "timeout", "crashed"
STATUSES = (OK, FAILED, TIMEOUT, CRASHED)


class ExecutorError(RuntimeError):
    """The executor could not run an evaluation: not the candidate's failure, so it is not logged."""


@dataclass(frozen=True)
class EvalResult:
    """One evaluation. A failed or timed-out one has `value = inf`, so it ranks last."""

    value: float
    status: str = OK
    """`"ok"`, `"failed"`, `"timeout"` or `"crashed"` (it killed the worker evaluating it)."""
    reason: str = ""
    """Why it failed (exception text, NaN, timeout), empty if it did not."""
    seconds: float = 0.0
    """Wall time of the evaluation (s)."""

    @property
    def ok(self) -> bool:
        return self.status == OK


def evaluate_one(objective: Callable, x: np.ndarray, timeout: float | None = None) -> EvalResult:
    """Call `objective(x)`; turn exceptions, non-finite values and timeouts into failures.

    A timeout runs the objective in a thread and stops waiting after `timeout`
    seconds; Python cannot kill a thread, so a hung objective keeps its thread
    until it returns, and slows what the process does next (a docking solve left
    running beside another slowed it by 1.24x; a busy pure-Python loop, by 6x).
    Objectives should bound their own solvers: the docking objective of
    `make_objective(..., timeout=...)` stops its solve at the same timeout.
    """
    t0 = time.perf_counter()
    if timeout is None:
        outcome = _call(objective, x)
    else:
        box: list = []
        worker = threading.Thread(target=lambda: box.append(_call(objective, x)), daemon=True)
        worker.start()
        worker.join(timeout)
        outcome = box[0] if box else (None, TIMEOUT, f"no result after {timeout} s")
    value, status, reason = outcome
    seconds = time.perf_counter() - t0
    if status != OK:
        return EvalResult(math.inf, status, reason, seconds)
    return EvalResult(value, OK, "", seconds)


def _call(objective: Callable, x: np.ndarray) -> tuple[float | None, str, str]:
    try:
        out = objective(np.array(x, dtype=float))
    except Exception as exc:  # any failure of the objective ranks last, the run goes on
        return None, FAILED, f"{type(exc).__name__}: {exc}"
    if isinstance(out, Mapping):
        status = out.get("status", OK)
        if status != OK:
            return None, FAILED, f"status {status!r}"
        out = out.get("objective")
    try:
        value = float(out)
    except (TypeError, ValueError):
        return None, FAILED, f"objective returned {out!r}, not a number"
    if not math.isfinite(value):
        return None, FAILED, f"objective returned {value}"
    return value, OK, ""


class SerialExecutor:
    """Evaluates in this process, one after the other."""

    def map_unordered(self, objective: Callable, xs: Sequence[np.ndarray],
                      timeout: float | None) -> Iterator[tuple[int, EvalResult]]:
        for k, x in enumerate(xs):
            yield k, evaluate_one(objective, x, timeout)

    def close(self) -> None:
        pass


class ProcessExecutor:
    """A local process pool of `workers` processes; the objective must be picklable.

    The workers are started by a fork server (spawned where there is none), not forked from this process:
    a forked worker inherits the run log's lock, and one left behind by a main process killed alone
    (`kill -9`, the OOM killer) held it, so that `--resume` was refused as "another run"."""

    def __init__(self, workers: int):
        if workers < 1:
            raise ValueError(f"workers = {workers} is outside the valid range [1, inf)")
        self.workers = workers
        self._pool = _process_pool(workers)

    def map_unordered(self, objective, xs, timeout):
        _check_picklable(objective)
        futures = {self._pool.submit(evaluate_one, objective, x, timeout): k for k, x in enumerate(xs)}
        lost = []  # a worker died: this one's, or a neighbour's
        yield from _completed(((futures[f], f) for f in concurrent.futures.as_completed(futures)),
                              BrokenProcessPool, lost)
        if lost:
            self._pool.shutdown(wait=False, cancel_futures=True)
            self._pool = _process_pool(self.workers)
            yield from _one_at_a_time(objective, {k: xs[k] for k in sorted(lost)}, timeout)

    def close(self) -> None:
        self._pool.shutdown(wait=True, cancel_futures=True)


class DaskExecutor:
    """Evaluations as tasks on a Dask distributed cluster.

    `client` is a `dask.distributed.Client`, or an address (`"tcp://host:8786"`)
    to connect one; a client made here is closed by `close`.
    """

    def __init__(self, client):
        from dask import distributed

        self._distributed = distributed
        self._own = not isinstance(client, distributed.Client)
        self.client = distributed.Client(client) if self._own else client

    def map_unordered(self, objective, xs, timeout):
        # The objective goes as pickle's own bytes: Dask's serialisation sends a numpy array out of band and
        # rebuilds it unaligned (at an address 22 bytes past 64), where a matrix-vector product sums in
        # another order, and 28-67 of a paper run's 257 values differed from serial in their last bits.
        blob = _check_picklable(objective)
        futures = [self.client.submit(_evaluate_pickled, blob, x, timeout, pure=False) for x in xs]
        index = {fut.key: k for k, fut in enumerate(futures)}
        # Dask counts a worker's death against every task it was processing (a worker holds more than the
        # one it runs), so a neighbour of the culprit can be named too.
        lost = []
        yield from _completed(((index[f.key], f) for f in self._distributed.as_completed(futures)),
                              self._distributed.KilledWorker, lost)
        for k in sorted(lost):
            # Alone on the cluster, a task that kills its workers again is the design's crash.
            start = time.perf_counter()
            fut = self.client.submit(_evaluate_pickled, blob, xs[k], timeout, pure=False)
            try:
                yield k, fut.result()
            except self._distributed.KilledWorker as exc:
                yield k, _crashed(exc, start)
            except Exception as exc:
                raise _executor_error(k, exc) from exc

    def close(self) -> None:
        if self._own:
            self.client.close()


def _process_pool(workers: int) -> concurrent.futures.ProcessPoolExecutor:
    return concurrent.futures.ProcessPoolExecutor(max_workers=workers, mp_context=_pool_context(),
                                                  initializer=_end_with, initargs=(os.getpid(),))


def _one_at_a_time(objective: Callable, xs: dict[int, np.ndarray],
                   timeout: float | None) -> Iterator[tuple[int, EvalResult]]:
    """Each candidate alone in a one-worker pool: a worker that dies now was killed by the candidate it
    was evaluating, which is that candidate's failure (status "crashed"); the next one gets a new pool."""
    pool = None
    try:
        for k, x in xs.items():
            pool = pool or _process_pool(1)
            start = time.perf_counter()
            try:
                yield k, pool.submit(evaluate_one, objective, x, timeout).result()
            except BrokenProcessPool as exc:
                yield k, _crashed(exc, start)
                pool.shutdown(wait=True)
                pool = None
    finally:
        if pool is not None:
            pool.shutdown(wait=True)


def _completed(done: Iterator, worker_died: type[Exception], lost: list[int]) -> Iterator[tuple[int, EvalResult]]:
    """(index, result) of each (index, future) in `done`; the index of one whose worker died (`worker_died`)
    goes to `lost`, for evaluating alone; any other error is the executor's."""
    for k, fut in done:
        try:
            result = fut.result()
        except worker_died:
            lost.append(k)
            continue
        except Exception as exc:
            raise _executor_error(k, exc) from exc
        yield k, result


def _crashed(exc: Exception, start: float) -> EvalResult:
    """A candidate that killed the worker evaluating it alone: the design's failure."""
    return EvalResult(math.inf, CRASHED, f"the worker evaluating it died ({exc})",
                      time.perf_counter() - start)


def _end_with(parent: int) -> None:
    """Pool-worker initializer: end this worker when the process that made the pool has ended, so that a
    run killed alone leaves no worker behind (it would finish its solve on a core no one reads)."""
    def watch():
        try:
            fd = os.pidfd_open(parent)  # readable once the process has exited (Linux 5.3+)
            select.select([fd], [], [])
        except (AttributeError, OSError):  # no pidfd here, or the parent has gone already
            while _alive(parent):
                time.sleep(1.0)
        os._exit(1)

    threading.Thread(target=watch, name="puzzlebot-end-with-parent", daemon=True).start()


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        pass
    return True


def _pool_context():
    methods = multiprocessing.get_all_start_methods()
    return multiprocessing.get_context("forkserver" if "forkserver" in methods else "spawn")


def _executor_error(index: int, exc: Exception) -> ExecutorError:
    return ExecutorError(f"candidate {index} of this generation could not be evaluated: {type(exc).__name__}: "
                         f"{exc}; the log keeps the evaluations that completed, and --resume (resume=True) "
                         "evaluates the rest once the workers are sound")


def _evaluate_pickled(blob: bytes, x: np.ndarray, timeout: float | None) -> EvalResult:
    return evaluate_one(pickle.loads(blob), x, timeout)


def _check_picklable(objective: Callable) -> bytes:
    # Workers in other processes get the objective pickled; one that does not pickle would fail every
    # evaluation, each looking like the candidate's failure.
    try:
        return pickle.dumps(objective)
    except Exception as exc:
        raise ExecutorError(f"objective {objective!r} cannot be sent to worker processes: it does not pickle "
                            f"({type(exc).__name__}: {exc}); valid: a module-level function or a picklable "
                            "callable object, or the serial executor (workers = 1)") from exc


def make_executor(workers: int = 1, scheduler: str | None = None):
    """`DaskExecutor(scheduler)` if a scheduler address is given, else a process pool
    of `workers` (or `SerialExecutor` for `workers == 1`)."""
    if scheduler:
        return DaskExecutor(scheduler)
    if workers < 1:
        raise ValueError(f"workers = {workers} is outside the valid range [1, inf)")
    return SerialExecutor() if workers == 1 else ProcessExecutor(workers)


class RunLog:
    """The JSON-lines log of a run: a header record, then one record per evaluation.

    Each evaluation record is keyed by `(generation, index)` and holds the
    candidate `x`; it is appended and fsynced as soon as the evaluation
    completes. `open` checks that an existing log belongs to the same run
    (same header) and returns the evaluations it holds, so a resumed run
    re-evaluates nothing that was logged.
    """

    def __init__(self, path: str | Path, header: dict):
        self.path = Path(path)
        self.header = {"type": "header", "version": LOG_VERSION, **header}
        self._lock_file = None

    def close(self) -> None:
        """Release the log's lock (`open` takes it): another run may then write the log."""
        if self._lock_file is not None:
            self._lock_file.close()
            self._lock_file = None

    def _lock(self) -> None:
        # One writer per log: two runs resuming one log at once logged its evaluations twice, and every
        # resume after that was refused. An advisory lock on a file beside it, released when the
        # process ends however it ends. (Not on Windows, which has no fcntl: there, one run at a time.)
        try:
            import fcntl
        except ImportError:
            return
        self.path.parent.mkdir(parents=True, exist_ok=True)
        lock = self.path.with_name(self.path.name + ".lock")
        fh = open(lock, "w")
        try:
            fcntl.flock(fh, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            fh.close()
            raise ValueError(f"log {self.path} is being written by another run (it holds {lock}); valid: one "
                             "run per log at a time: wait for it, or choose another output directory") from None
        self._lock_file = fh

    def open(self, resume: bool) -> dict[tuple[int, int], dict]:
        """Start a new log, or with `resume` read the evaluations of an existing one.

        A resume needs the log to exist (a mistyped output directory would otherwise start a fresh
        run of hours without a word); one that holds only a torn header starts afresh.
        """
        if resume and not self.path.exists():
            raise ValueError(f"log {self.path} does not exist: nothing to resume; valid: the log of an earlier "
                             "run (its --out), or no --resume (resume=False) to start one")
        self._lock()
        try:
            return self._open(resume)
        except BaseException:
            self.close()
            raise

    def _open(self, resume: bool) -> dict[tuple[int, int], dict]:
        records = _read_jsonl(self.path)
        if records and not resume:
            raise ValueError(f"log {self.path} already holds {len(records)} records; "
                             "pass resume=True (--resume) to continue it or choose another output directory")
        if not records:
            if self.path.exists():
                self.path.unlink()  # an empty or torn header line only
            _append_jsonl(self.path, self.header)
            return {}
        head = records[0]
        if head.get("type") != "header":
            raise ValueError(f"log {self.path}: the first record is not a header: {head}")
        want = json.loads(json.dumps(self.header))
        diff = sorted(k for k in set(want) | set(head) if want.get(k) != head.get(k))
        if diff:
            shown = "; ".join(f"{k}: log has {head.get(k)!r}, this run has {want.get(k)!r}" for k in diff)
            raise ValueError(f"log {self.path} belongs to another run ({shown})")
        done: dict[tuple[int, int], dict] = {}
        for number, rec in enumerate(records[1:], 2):
            if not {"generation", "index", "x", "status"} <= set(rec):
                raise ValueError(f"log {self.path}:{number} is not an evaluation record: {rec}")
            _check_record(rec, f"log {self.path}:{number}")
            key = (rec["generation"], rec["index"])
            if key in done:
                raise ValueError(f"log {self.path} holds evaluation {key} twice")
            done[key] = rec
        if self._torn():
            self._truncate_torn_tail()
        return done

    def append(self, generation: int, index: int, x: np.ndarray, result: EvalResult) -> None:
        _append_jsonl(self.path, {
            "type": "eval", "generation": generation, "index": index, "x": [float(v) for v in x],
            "value": result.value if result.ok else None, "status": result.status,
            "reason": result.reason, "seconds": result.seconds,
        })

    def _torn(self) -> bool:
        data = self.path.read_bytes()
        return bool(data) and not data.endswith(b"\n")

    def _truncate_torn_tail(self) -> None:
        # A writer killed mid-line leaves a partial record; cut it so the next
        # append starts on a fresh line.
        data = self.path.read_bytes()
        with open(self.path, "r+b") as fh:
            fh.truncate(data.rfind(b"\n") + 1)


def _check_record(rec: dict, where: str) -> None:
    """An evaluation record as `RunLog.append` writes it, or a ValueError naming the field, its value and what
    is valid (a record damaged by hand or by a disk would otherwise fail later as a KeyError or be taken as
    another candidate's)."""
    for name in ("generation", "index"):
        if not (isinstance(rec[name], int) and not isinstance(rec[name], bool) and rec[name] >= 0):
            raise ValueError(f"{where}: {name} = {rec[name]!r} is invalid; valid: an integer >= 0")
    if rec["status"] not in STATUSES:
        raise ValueError(f"{where}: status = {rec['status']!r} is invalid; valid: {', '.join(STATUSES)}")
    value = rec.get("value")
    if rec["status"] == OK and not (isinstance(value, (int, float)) and not isinstance(value, bool)
                                    and math.isfinite(value)):
        raise ValueError(f"{where}: value = {value!r} is invalid for status 'ok'; valid: a finite number")
    if not (isinstance(rec["x"], list) and all(isinstance(v, (int, float)) for v in rec["x"])):
        raise ValueError(f"{where}: x = {rec['x']!r} is invalid; valid: a list of numbers")


def result_from_record(rec: dict) -> EvalResult:
    """The `EvalResult` that a log record stands for."""
    if rec["status"] == OK:
        return EvalResult(float(rec["value"]), OK, "", rec.get("seconds", 0.0))
    return EvalResult(math.inf, rec["status"], rec.get("reason", ""), rec.get("seconds", 0.0))


# The run log's writer and reader: every record flushed to disk before the
# next evaluation is consumed; a line torn by a kill is dropped on reading.
def _append_jsonl(path: Path, record: dict) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    with open(path, "a") as fh:
        fh.write(json.dumps(record, allow_nan=False) + "\n")
        fh.flush()
        os.fsync(fh.fileno())


def _read_jsonl(path: Path) -> list[dict]:
    if not path.exists():
        return []
    records = []
    with open(path) as fh:
        for number, line in enumerate(fh, 1):
            if not line.endswith("\n"):
                break  # the writer was killed mid-line
            try:
                records.append(json.loads(line))
            except json.JSONDecodeError as exc:
                raise ValueError(f"log {path}:{number} is not a JSON record ({exc}); the log was changed by "
                                 "something other than a run") from None
    return records
