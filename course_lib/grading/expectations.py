"""Stored expected outputs of the public checks, so that self-checks need no reference.

A public check compares the student's output on *fixed* inputs with ``grader.expected(*inputs)``.
The student edition holds no reference implementation: ``expected`` reads the output from
``course_lib/grading/expected/<lab>.pkl``. ``course release`` writes that file by running every
public check of the lab with the instructor's reference in place of the student's function while
:func:`recording` (see :func:`record_lab`); CI checks that the stored file equals a fresh recording.

Entries are found by the grader's name and the *structure* of the inputs (types, shapes, dtypes,
integers and strings: never the bytes of a float), and then by the inputs themselves, stored with
the output and compared within :data:`INPUT_RTOL`. A check's public inputs come from a fixed
seed, but numbers built from them by numpy's or torch's vectorized ``exp``, ``tanh`` or sums
differ in their last bits from one CPU's SIMD path to another: a lookup keyed on those bytes
would miss on another machine and cost a correct answer its point. An explicit ``key`` names the
entry where the inputs are not plain data (an environment).
"""

from __future__ import annotations

import contextlib
import dataclasses
import hashlib
import pickle
from collections.abc import Callable
from pathlib import Path

import numpy as np

STORE = Path(__file__).resolve().parent / "expected"

_recording: dict | None = None  # while recording: {"references": {...}, "values": {...}}
_loaded: dict[str, dict] = {}
_store_only = False  # inside stored_only(): a missing entry raises even where a reference exists


#: inputs within this relative distance (plus :data:`INPUT_ATOL`) are the same input. Two CPU
#: paths disagree in the last one or two bits of a vectorized ``exp`` (a relative 1e-16..1e-15,
#: compounded over a few operations to well under 1e-12); two distinct inputs of a check differ
#: in their leading digits. 1e-9 sits orders of magnitude from both.
INPUT_RTOL = 1e-9
INPUT_ATOL = 1e-12


class ExpectationMissing(Exception):
    """No stored output for a public check's input: a defect of the release, not of the answer.

    CI's drift test records every public check on both CPU paths and fails on it; a student's
    self-check that meets one reports the check as not checked, never as failed.
    """


def store_path(lab: str) -> Path:
    return STORE / f"{lab}.pkl"


def digest(obj) -> str:
    """A stable digest of plain data: numbers, strings, arrays, tensors, tuples, dicts, dataclasses."""
    h = hashlib.sha256()
    _feed(h, obj)
    return h.hexdigest()[:24]


def structure(obj) -> str:
    """A digest of what :func:`digest` sees, less the values of floats (kept: their types, shapes
    and dtypes, and every integer, bool and string): the same on every CPU."""
    h = hashlib.sha256()
    _feed(h, obj, floats=False)
    return h.hexdigest()[:24]


def _feed(h, obj, floats: bool = True):
    if isinstance(obj, float | np.floating | complex | np.complexfloating) and not floats:
        h.update(f"{type(obj).__name__};".encode())
    elif obj is None or isinstance(obj, bool | int | float | str | np.generic):
        h.update(f"{type(obj).__name__}:{obj!r};".encode())
    elif isinstance(obj, np.ndarray):
        array = np.ascontiguousarray(obj)
        h.update(f"array:{array.dtype.str}:{array.shape};".encode())
        if floats or array.dtype.kind not in "fc":
            h.update(array.tobytes())
    elif hasattr(obj, "detach") and hasattr(obj, "numpy"):  # torch tensor
        _feed(h, obj.detach().cpu().numpy(), floats)
    elif isinstance(obj, tuple | list):
        h.update(f"{type(obj).__name__}[{len(obj)}](".encode())
        for item in obj:
            _feed(h, item, floats)
        h.update(b")")
    elif isinstance(obj, dict):
        h.update(f"dict[{len(obj)}](".encode())
        for k in sorted(obj, key=repr):
            _feed(h, k, floats)
            _feed(h, obj[k], floats)
        h.update(b")")
    elif dataclasses.is_dataclass(obj):
        h.update(f"{type(obj).__qualname__}(".encode())
        for f in dataclasses.fields(obj):
            _feed(h, f.name, floats)
            _feed(h, getattr(obj, f.name), floats)
        h.update(b")")
    else:
        raise TypeError(
            f"cannot digest a {type(obj).__name__}: give expected(..., key='...') for such inputs"
        )


def difference(a, b, rtol: float = 1e-9, atol: float = 1e-12, scale: float | None = None):
    """Where ``a`` and ``b`` (plain data, as :func:`digest` takes) differ, or None if they agree.

    Floats may differ by ``atol + rtol |b|``: a reference's last bit depends on the CPU (numpy's
    SIMD ``exp`` and sums), so a recording made on one machine is compared with another's this way.
    Arrays of a type less precise than float64 (torch's float32) may differ by 100 of their own
    ulps, relative and of ``scale``: the largest magnitude of such arrays anywhere in ``b``
    (:func:`_precision`). Returns a description of the first difference, or None.
    """
    if scale is None:
        scale = _magnitude(b)
    if hasattr(a, "detach") and hasattr(a, "numpy"):
        a = a.detach().cpu().numpy()
    if hasattr(b, "detach") and hasattr(b, "numpy"):
        b = b.detach().cpu().numpy()
    if isinstance(a, np.ndarray) or isinstance(b, np.ndarray):
        a, b = np.asarray(a), np.asarray(b)
        if a.shape != b.shape or a.dtype.kind != b.dtype.kind:
            return f"array {a.dtype}{a.shape} against {b.dtype}{b.shape}"
        if a.dtype.kind in "fc":
            rtol, atol = _precision(a, b, rtol, atol, scale)
            ok = np.isclose(a, b, rtol=rtol, atol=atol, equal_nan=True)
            return None if ok.all() else f"{int((~ok).sum())} of {a.size} entries differ"
        return None if np.array_equal(a, b) else "arrays differ"
    if isinstance(a, float | np.floating) and isinstance(b, float | np.floating):
        ok = np.isclose(a, b, rtol=rtol, atol=atol, equal_nan=True)
        return None if ok else f"{a!r} against {b!r}"
    if type(a) is not type(b):
        return f"a {type(a).__name__} against a {type(b).__name__}"
    if isinstance(a, tuple | list):
        if len(a) != len(b):
            return f"length {len(a)} against {len(b)}"
        for i, (x, y) in enumerate(zip(a, b)):
            if (d := difference(x, y, rtol, atol, scale)) is not None:
                return f"[{i}]: {d}"
        return None
    if isinstance(a, dict):
        if set(a) != set(b):
            return f"keys {sorted(a, key=repr)} against {sorted(b, key=repr)}"
        for k in a:
            if (d := difference(a[k], b[k], rtol, atol, scale)) is not None:
                return f"[{k!r}]: {d}"
        return None
    if dataclasses.is_dataclass(a):
        return difference(
            [getattr(a, f.name) for f in dataclasses.fields(a)],
            [getattr(b, f.name) for f in dataclasses.fields(b)],
            rtol,
            atol,
            scale,
        )
    return None if a == b else f"{a!r} against {b!r}"


def _precision(a, b, rtol: float, atol: float, scale: float) -> tuple[float, float]:
    """``(rtol, atol)`` no tighter than 100 ulps of the less precise of ``a`` and ``b``, the
    absolute part relative to ``scale``.

    A float32 network's parameters after an optimizer step move by a few ulps of the largest
    parameter from one SIMD path to another (its initial weights too: torch draws them with a
    vectorized ``normal_``), so a small entry's step is only as precise as the largest one; the
    lab's own checks compare such steps relative to the largest (1e-4 of it), 8 times looser.
    """
    eps = max(np.finfo(a.dtype).eps, np.finfo(b.dtype).eps)
    if eps <= np.finfo(np.float64).eps:
        return rtol, atol
    return max(rtol, 100 * eps), max(atol, 100 * eps * scale)


def _magnitude(obj) -> float:
    """The largest magnitude of the arrays less precise than float64 inside ``obj`` (0 if none)."""
    if hasattr(obj, "detach") and hasattr(obj, "numpy"):
        obj = obj.detach().cpu().numpy()
    if isinstance(obj, np.ndarray):
        if obj.dtype.kind == "f" and obj.size and np.finfo(obj.dtype).bits < 64:
            return float(np.nanmax(np.abs(obj), initial=0.0))
        return 0.0
    if isinstance(obj, tuple | list):
        return max((_magnitude(x) for x in obj), default=0.0)
    if isinstance(obj, dict):
        return max((_magnitude(x) for x in obj.values()), default=0.0)
    return 0.0


def _key(grader_name: str, args: tuple, kwargs: dict, key: str | None) -> str:
    return f"{grader_name}:{key}" if key else f"{grader_name}:{structure((args, kwargs))}"


def _plain(value):
    """``value`` with torch tensors as numpy arrays (what is stored and compared)."""
    if hasattr(value, "detach") and hasattr(value, "numpy"):
        return value.detach().cpu().numpy()
    if isinstance(value, tuple | list):
        return type(value)(_plain(v) for v in value)
    if isinstance(value, dict):
        return {k: _plain(v) for k, v in value.items()}
    return value


def _same_input(a, b) -> bool:
    return difference(a, b, rtol=INPUT_RTOL, atol=INPUT_ATOL) is None


def find(entries: list, inputs, explicit: bool):
    """The stored ``(inputs, value)`` of ``entries`` whose inputs match ``inputs``, or None.

    An entry named by an explicit key is the only one of its key: its inputs are not compared.
    """
    for stored_inputs, value in entries:
        if explicit or _same_input(inputs, stored_inputs):
            return stored_inputs, value
    return None


def lookup(grader, args: tuple, kwargs: dict, key: str | None, using=None):
    """``grader.expected(*args, **kwargs)``: the stored output (or, while recording, the reference's).

    Raises :class:`ExpectationMissing` where no stored input of this structure matches.
    """
    if grader.lab is None:
        raise ValueError(f"grader {grader.name!r} has no lab: set Grader(..., lab=...)")
    entry = _key(grader.name, args, kwargs, key)
    inputs = None if key else _plain((_copy(args), dict(kwargs)))
    if _recording is not None:
        reference = _recording["references"].get(grader.name)
        if reference is None:
            raise KeyError(f"no reference for {grader.name!r} while recording {grader.lab}")
        if using is None:
            value = reference(*_copy(args), **kwargs)
        else:
            value = using(reference, *_copy(args), **kwargs)
        value = _plain(value)
        entries = _recording["values"].setdefault(entry, [])
        if find(entries, inputs, explicit=key is not None) is None:
            entries.append((inputs, value))
        return value
    values = _loaded.get(grader.lab)
    if values is None:
        path = store_path(grader.lab)
        if not path.is_file():
            raise ExpectationMissing(
                f"the stored expectations of {grader.lab} are missing ({path})"
            )
        values = _loaded[grader.lab] = load_store(grader.lab)
    found = find(values.get(entry, []), inputs, explicit=key is not None)
    if found is None:
        reference = None if _store_only else instructor_reference(grader)
        if reference is not None:  # the instructor's edition grades with the reference itself
            value = (
                reference(*_copy(args), **kwargs)
                if using is None
                else using(reference, *_copy(args), **kwargs)
            )
            return _plain(value)
        raise ExpectationMissing(
            f"no stored expectation of {grader.name} for this input (entry {entry}): the lab's "
            "stored values are out of date; the instructor must run 'course release'"
        )
    return found[1]


def instructor_reference(grader) -> Callable | None:
    """The reference of the instructor's grader named like ``grader``, where ``graders/`` exists
    (the instructor's edition), else None."""
    import importlib
    import importlib.util

    try:
        if importlib.util.find_spec("graders") is None:
            return None
        module = importlib.import_module(f"graders.{grader.lab}")
    except ImportError:
        return None
    for value in vars(module).values():
        if getattr(value, "name", None) == grader.name and getattr(value, "reference", None):
            return value.reference
    return None


def _copy(args: tuple) -> tuple:
    return tuple(a.copy() if isinstance(a, np.ndarray) else a for a in args)


@contextlib.contextmanager
def recording(references: dict[str, Callable]):
    """Inside the block, ``expected`` runs ``references[grader.name]`` and records the output."""
    global _recording
    previous, _recording = _recording, {"references": references, "values": {}}
    try:
        yield _recording["values"]
    finally:
        _recording = previous


@contextlib.contextmanager
def stored_only():
    """Inside the block, :func:`lookup` reads the store alone, as in the student edition: the
    instructor's references never stand in for a missing entry (tests of the store use it)."""
    global _store_only
    previous, _store_only = _store_only, True
    try:
        yield
    finally:
        _store_only = previous


def record_lab(graders: dict[str, object]) -> dict:
    """Run every public check of ``graders`` (instructor graders, with references) on its reference.

    Returns the recorded ``{entry: [(inputs, expected output), ...]}``; raises if a reference
    fails a public check.
    """
    references = {g.name: g.reference for g in graders.values()}
    with recording(references) as values:
        for grader in graders.values():
            if grader.outcome:
                continue
            results = grader.evaluate(grader.reference, "public", own_work=False)
            failed = [f"{r.name}: {r.message}" for r in results if not r.passed]
            if failed:
                raise RuntimeError(
                    f"the reference of {grader.name} fails its public checks: {failed}"
                )
    return dict(values)


def drift(fresh: dict, stored: dict) -> list[str]:
    """Where a fresh recording (:func:`record_lab`) and a stored one disagree, one line each.

    Inputs are matched within :data:`INPUT_RTOL` and outputs compared with :func:`difference`
    (1e-9 relative): a store recorded on another CPU is current if every fresh input finds its
    stored twin with the same output.
    """
    problems = []
    for entry in sorted(set(fresh) | set(stored)):
        if entry not in stored or entry not in fresh:
            where = "stored" if entry in stored else "recorded"
            problems.append(f"{entry}: only {where}")
            continue
        explicit = all(inputs is None for inputs, _ in fresh[entry])
        if len(fresh[entry]) != len(stored[entry]):
            problems.append(f"{entry}: {len(fresh[entry])} inputs against {len(stored[entry])}")
        for i, (inputs, value) in enumerate(fresh[entry]):
            found = find(stored[entry], inputs, explicit)
            if found is None:
                problems.append(f"{entry}: input {i} has no stored twin")
            elif (d := difference(value, found[1])) is not None:
                problems.append(f"{entry}: input {i}: {d}")
    return problems


FORMAT = 2  # the store's layout: {"format": 2, "entries": {entry: [(inputs, value), ...]}}


def write_store(lab: str, values: dict) -> Path:
    STORE.mkdir(parents=True, exist_ok=True)
    path = store_path(lab)
    with open(path, "wb") as f:
        pickle.dump({"format": FORMAT, "entries": dict(sorted(values.items()))}, f, protocol=4)
    _loaded.pop(lab, None)
    return path


def load_store(lab: str) -> dict:
    """``{entry: [(inputs, value), ...]}`` of ``lab``'s stored expectations."""
    with open(store_path(lab), "rb") as f:
        data = pickle.load(f)
    if not isinstance(data, dict) or data.get("format") != FORMAT:
        raise ExpectationMissing(
            f"the stored expectations of {lab} have an old layout: run 'course release {lab}'"
        )
    return data["entries"]
