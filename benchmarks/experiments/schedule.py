"""Running the plan: each cell in a process of its own (one torch thread), under a lock file that tells other
invocations it is running; fine-tune cells wait for their source model."""

from __future__ import annotations

import contextlib
import fcntl
import time
import traceback
from collections.abc import Sequence

from . import plan, store, train, zoo
from .cells import Cell, Settings


def run_cell(cell: Cell, settings: Settings) -> tuple[str, str]:
    """Run one cell with its output in results/logs/<cell>.log; returns (status, message). Safe in a worker."""
    zoo.set_one_thread()
    settings.logs_dir.mkdir(parents=True, exist_ok=True)
    # Held while the cell runs, released by the OS if the process dies: a second invocation skips the cell.
    lock = open(settings.logs_dir / f"{cell.name}.running", "w")
    try:
        fcntl.flock(lock, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        lock.close()
        return "skipped", "running in another process"
    # A process plans its queue once; another may have finished this cell since (and released the lock): two
    # processes that finished their cells together each started the other's cell again.
    with store.results_lock(settings):
        done_keys = store.finished_keys(settings)
    if cell.finished(done_keys):
        lock.close()
        return "skipped", "finished in another process"
    start = time.perf_counter()
    try:
        with open(settings.logs_dir / f"{cell.name}.log", "w") as log, \
                contextlib.redirect_stdout(log), contextlib.redirect_stderr(log):
            try:
                if cell.strategy == "scratch":
                    rows = train.train_cell(cell, settings)
                else:
                    fine_tune, why = zoo.load_fine_tune()
                    if fine_tune is None:
                        return "pending", why
                    rows = train.fine_tune_cell(cell, settings, fine_tune)
            except Exception:
                traceback.print_exc()
                raise
        rates = ", ".join(f"{r['eval_env']} {float(r['success_rate']):.0%}" for r in rows)
        return "done", f"{time.perf_counter() - start:.0f} s: {rates}"
    except Exception as error:
        return "failed", f"{type(error).__name__}: {error} (see {settings.logs_dir / (cell.name + '.log')})"
    finally:
        lock.close()


def _worker_init() -> None:
    zoo.set_one_thread()


def run_plan(cells: Sequence[Cell], settings: Settings, jobs: int) -> int:
    """Run the todo cells, `jobs` at a time; returns the number of failed cells."""
    statuses = plan.print_plan(cells, settings, jobs)
    todo = [c for c in cells if statuses[c.name] == "todo"]
    for cell in cells:
        if statuses[cell.name] == "pending":
            print(f"skip {cell.name}: {zoo.load_fine_tune()[1]}")
        elif statuses[cell.name] == "needs-source":
            print(f"skip {cell.name}: needs results/models/{cell.source}.zip (train it: --only {cell.source})")
    failed: set[str] = set()
    finished: set[str] = set()

    def ready(cell: Cell) -> bool:
        return cell.source is None or (settings.models_dir / f"{cell.source}.zip").is_file()

    def report(cell: Cell, status: str, message: str, index: int) -> None:
        print(f"[{index}/{len(todo)}] {cell.name}: {status} {message}", flush=True)
        (failed if status == "failed" else finished).add(cell.name)

    def blocked(cell: Cell) -> bool:  # a fine-tune or continued run whose source failed in this run
        return cell.source is not None and cell.source in failed

    index = 0
    queue = list(todo)
    if jobs == 1:
        for cell in queue:
            index += 1
            if blocked(cell) or not ready(cell):
                report(cell, "skipped", f"no source model {cell.source}.zip", index)
                continue
            report(cell, *run_cell(cell, settings), index)
    else:
        import concurrent.futures
        import multiprocessing

        context = multiprocessing.get_context("spawn")  # fresh interpreters: no forked torch state
        with concurrent.futures.ProcessPoolExecutor(jobs, mp_context=context, initializer=_worker_init,
                                                    max_tasks_per_child=1) as pool:
            running: dict[concurrent.futures.Future, Cell] = {}
            try:
                while queue or running:
                    for cell in list(queue):
                        if len(running) >= jobs:
                            break
                        if blocked(cell):
                            queue.remove(cell)
                            index += 1
                            report(cell, "skipped", f"source {cell.source} failed", index)
                        elif ready(cell):
                            queue.remove(cell)
                            running[pool.submit(run_cell, cell, settings)] = cell
                    if not running:  # only cells waiting on a source that will not come
                        for cell in queue:
                            index += 1
                            report(cell, "skipped", f"no source model {cell.source}.zip", index)
                        break
                    done, _ = concurrent.futures.wait(running, return_when=concurrent.futures.FIRST_COMPLETED)
                    for future in done:
                        cell = running.pop(future)
                        index += 1
                        try:
                            status, message = future.result()
                            report(cell, status, message, index)
                        except Exception as error:  # the worker died (killed, out of memory)
                            report(cell, "failed", f"worker: {type(error).__name__}: {error}", index)
            except KeyboardInterrupt:
                pool.shutdown(wait=False, cancel_futures=True)
                raise
    return len(failed)

