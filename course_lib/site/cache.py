"""Executed lectures, cached so that the site reuses the lecture runs instead of retraining.

A lecture executed by the lecture tests (``tests/test_notebooks.py``) or by ``course site`` is saved
as ``course_output/executed/NAME.ipynb`` (git-ignored) with, in its metadata ``course_execution``:
the SHA-256 of the source notebook's bytes, the UTC time it was executed, the seconds it took and
the id of the run that executed it (the pytest session, or ``None`` for ``course site``). A cached
notebook is *fresh* while the source's hash matches: the site then uses its outputs as they are.

One lock file per lecture lets two processes (two pytest workers, a test and ``course site``) share
the work: whoever takes the lock first executes the lecture, the other waits and reuses it.
"""

from __future__ import annotations

import datetime as dt
import hashlib
import os
import shutil
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

import nbformat
from nbclient.exceptions import CellExecutionError

KEY = "course_execution"
# Version of what an entry holds; entries of another version count as missing. 2: figures kept
# (the kernel draws with matplotlib's inline backend whatever MPLBACKEND the caller has).
FORMAT = 2
INLINE_BACKEND = "module://matplotlib_inline.backend_inline"


@dataclass(frozen=True)
class Executed:
    """One cached execution of a lecture."""

    notebook: nbformat.NotebookNode
    source_sha256: str
    executed_at: dt.datetime  # UTC
    seconds: float
    run_id: str | None


class LectureFailed(CellExecutionError):
    """A lecture raised while being executed: which lecture, which cell (1-based, counting every
    cell), and what it raised. ``str()`` is nbclient's full report; :attr:`summary` is one line."""

    def __init__(self, traceback: str, ename: str, evalue: str, source=None, cell=None):
        super().__init__(traceback, ename, evalue)
        self.source, self.cell = (Path(source) if source else None), cell

    def __reduce__(self):
        return type(self), (self.traceback, self.ename, self.evalue, self.source, self.cell)

    @property
    def summary(self) -> str:
        """``NAME.ipynb, cell K: Error: message`` (the message's first line)."""
        name = self.source.name if self.source else "a lecture"
        where = f", cell {self.cell}" if self.cell else ""
        first = (str(self.evalue).strip().splitlines() or [""])[0]
        return f"{name}{where}: {self.ename}: {first}"


def _failed_cell(nb: nbformat.NotebookNode) -> int | None:
    """1-based index of the first cell holding an error output."""
    for k, cell in enumerate(nb.cells, start=1):
        if any(o.get("output_type") == "error" for o in cell.get("outputs", [])):
            return k
    return None


def source_hash(source: Path) -> str:
    """SHA-256 (hex) of the source notebook's bytes."""
    return hashlib.sha256(Path(source).read_bytes()).hexdigest()


def cache_path(cache_dir: Path, source: Path) -> Path:
    """Where the executed copy of ``source`` is kept: ``cache_dir/NAME.ipynb``."""
    return Path(cache_dir) / Path(source).name


def load(cache_dir: Path, source: Path) -> Executed | None:
    """The cached execution of ``source`` (fresh or stale), or ``None`` if there is none."""
    path = cache_path(cache_dir, source)
    if not path.is_file():
        return None
    try:
        nb = nbformat.read(path, as_version=4)
        meta = nb.metadata[KEY]
        if meta.get("format") != FORMAT:
            return None
        return Executed(
            notebook=nb,
            source_sha256=meta["source_sha256"],
            executed_at=dt.datetime.fromisoformat(meta["executed_at"]),
            seconds=float(meta["seconds"]),
            run_id=meta.get("run_id"),
        )
    except (KeyError, ValueError, TypeError, nbformat.reader.NotJSONError):
        return None  # a damaged or foreign file counts as missing


def fresh(cache_dir: Path, source: Path) -> Executed | None:
    """The cached execution of ``source`` if its source hash still matches, else ``None``."""
    entry = load(cache_dir, source)
    if entry is None or entry.source_sha256 != source_hash(source):
        return None
    return entry


def execute(source: Path, timeout: float) -> tuple[nbformat.NotebookNode, float]:
    """Execute a copy of ``source`` in a temporary folder; raise :class:`LectureFailed` (a
    ``CellExecutionError`` naming the lecture and the cell) on any cell error.

    Data files beside the notebook (anything that is not a notebook) are copied next to it.

    Returns:
        ``(executed notebook, seconds taken)``.
    """
    from nbclient import NotebookClient

    source = Path(source)
    nb = nbformat.read(source, as_version=4)
    with tempfile.TemporaryDirectory(prefix="course-exec-") as workdir:
        for extra in source.parent.iterdir():
            if extra.is_file() and extra.suffix != ".ipynb":
                shutil.copy(extra, workdir)
        client = NotebookClient(
            nb,
            timeout=max(60, int(timeout)),
            kernel_name="python3",
            resources={"metadata": {"path": workdir}},
        )
        start = time.perf_counter()
        # Pages to read, not a live run: no progress bars; figures drawn inline (as PNG outputs)
        # even when the caller runs headless with MPLBACKEND=Agg, which would drop them.
        env = {**os.environ, "COURSE_PROGRESS": "0", "MPLBACKEND": INLINE_BACKEND}
        try:
            client.execute(env=env)
        except CellExecutionError as error:
            raise LectureFailed(
                error.traceback, error.ename, error.evalue, source, _failed_cell(nb)
            ) from error
        seconds = time.perf_counter() - start
    return nb, seconds


def save(
    cache_dir: Path,
    source: Path,
    nb: nbformat.NotebookNode,
    seconds: float,
    run_id: str | None = None,
    sha256: str | None = None,
) -> Executed:
    """Write the executed ``nb`` of ``source`` into the cache, stamped now; returns the entry."""
    now = dt.datetime.now(dt.UTC).replace(microsecond=0)
    nb.metadata[KEY] = {
        "format": FORMAT,
        "source_sha256": sha256 or source_hash(source),
        "executed_at": now.isoformat(),
        "seconds": round(float(seconds), 2),
        "run_id": run_id,
    }
    path = cache_path(cache_dir, source)
    path.parent.mkdir(parents=True, exist_ok=True)
    partial = path.with_suffix(".ipynb.partial")
    nbformat.write(nb, partial)
    partial.replace(path)  # atomic: a reader never sees half a notebook
    return load(cache_dir, source)


def _lock(cache_dir: Path, source: Path):
    from filelock import FileLock

    Path(cache_dir).mkdir(parents=True, exist_ok=True)
    return FileLock(str(cache_path(cache_dir, source).with_suffix(".lock")))


def get(
    cache_dir: Path,
    source: Path,
    timeout: float,
    run_id: str | None = None,
    any_run: bool = False,
    wait: bool = True,
) -> Executed | None:
    """The fresh execution of ``source``, executing (and caching) it when needed.

    Args:
        cache_dir: the cache folder.
        source: the lecture notebook.
        timeout: per-cell time limit in seconds for an execution.
        run_id: the run asking; a new execution is stamped with it.
        any_run: reuse a fresh entry of any run; otherwise only one made by ``run_id`` (a test
            session re-executes each lecture once, even when an older run left a fresh entry).
        wait: if another process holds this lecture's lock, wait for it; with ``False`` return
            ``None`` at once instead (the caller does other work and comes back).

    Returns:
        The entry, or ``None`` only when ``wait`` is false and the lecture is being executed.
    """
    from filelock import Timeout

    lock = _lock(cache_dir, source)
    try:
        lock.acquire(timeout=-1 if wait else 0)
    except Timeout:
        return None
    try:
        sha = source_hash(source)
        entry = fresh(cache_dir, source)
        if entry is not None and (any_run or entry.run_id == run_id):
            return entry
        nb, seconds = execute(source, timeout)
        return save(cache_dir, source, nb, seconds, run_id=run_id, sha256=sha)
    finally:
        lock.release()


def get_all(
    cache_dir: Path,
    sources: list[Path],
    timeout_of,
    run_id: str | None = None,
    any_run: bool = True,
    on_executing=None,
    failures: dict | None = None,
) -> dict[Path, Executed | None]:
    """Fresh executions of every source, sharing the work with other processes.

    Lectures that another process is executing are skipped and come back to at the end, so two
    processes that need the same lectures split them instead of waiting for each other. The
    sources are taken from the last one, the order opposite to the lecture tests'.

    Args:
        timeout_of: ``source -> seconds`` of its per-cell time limit.
        on_executing: called with a source before it may be executed (e.g. to print progress).
        failures: if given, a lecture that raises (or times out, or kills its kernel) does not
            stop the others: ``failures[source]`` gets a one-line summary naming the lecture and
            the cell, and its entry is ``None``. Without it the first failure is raised.
    """
    from nbclient.exceptions import CellTimeoutError, DeadKernelError

    def attempt(source, wait):
        try:
            return get(
                cache_dir,
                source,
                timeout_of(source),
                run_id=run_id,
                any_run=any_run,
                wait=wait,
            )
        except (CellExecutionError, CellTimeoutError, DeadKernelError) as error:
            if failures is None:
                raise
            if isinstance(error, LectureFailed):
                failures[source] = error.summary
            else:
                first = (str(error).strip().splitlines() or [""])[0]
                failures[source] = f"{Path(source).name}: {type(error).__name__}: {first}"
            return False  # failed: not to be retried

    done: dict[Path, Executed] = {}
    todo = list(reversed(sources))
    while todo:
        postponed = []
        for source in todo:
            if on_executing is not None and fresh(cache_dir, source) is None:
                on_executing(source)
            entry = attempt(source, wait=False)
            if entry is None:
                postponed.append(source)
            else:
                done[source] = entry or None
        if postponed == todo:  # all busy elsewhere: wait for the first of them
            source = postponed.pop(0)
            done[source] = attempt(source, wait=True) or None
        todo = postponed
    return {source: done[source] for source in sources}
