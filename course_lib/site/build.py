"""``course site``: the course as a static website, built offline with Sphinx and myst-nb.

Pages: the syllabus (the README), every lecture with its outputs (figures, animations, tables)
taken from the executed-lecture cache (:mod:`course_lib.site.cache`) and its reading list, the
released student labs (``labs/``: stubs and public checks, nothing from ``solutions/``), and
Sphinx's own search (a local index, no server). Maths is typeset by the bundled MathJax 3
(:mod:`course_lib.site.mathjax`); the pages load no script, style or font from the network.

Each lecture page says when its outputs were computed. Lectures with no fresh cached execution
(missing, or whose source changed since) are executed first, or with ``execute=False`` shown
without outputs and marked "not yet executed". A lecture that raises while executed is reported in
one line naming it and the cell (:attr:`SiteReport.failed`); its page is built without outputs,
marked "execution failed", and the rest of the site is built as usual.

The output folder: a build writes :data:`MARKER` into it and replaces only a folder that holds
one (or the default ``course_output/site`` of a build made before the marker existed). A
non-empty folder without it is refused (:func:`check_out`): ``--out .`` never deletes a checkout.
"""

from __future__ import annotations

import copy
import datetime as dt
import os
import re
import shutil
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path

import nbformat

from course_lib.site import cache
from course_lib.site.mathjax import mathjax_dir
from course_lib.site.reading import reading_list

TITLE = "Learn or Optimize"
# The site's icon (so that browsers ask for no /favicon.ico): a pole on a cart.
FAVICON = (
    '<svg xmlns="http://www.w3.org/2000/svg" viewBox="0 0 16 16">'
    '<rect x="2" y="11" width="12" height="3" fill="#2a6"/>'
    '<line x1="8" y1="11" x2="11" y2="2" stroke="#248" stroke-width="2"/></svg>'
)

CONF = """
project = {title!r}
extensions = ["myst_nb", "sphinx.ext.mathjax"]
nb_execution_mode = "off"  # outputs come from the executed-lecture cache
nb_ipywidgets_js = {{}}  # no require.js / widget manager from a CDN
nb_merge_streams = True
myst_enable_extensions = ["dollarmath", "amsmath", "colon_fence"]
mathjax_path = "mathjax/tex-svg.js"  # bundled, relative to _static
html_theme = "alabaster"
html_theme_options = {{"page_width": "1240px", "sidebar_width": "240px"}}
html_title = {title!r}
html_static_path = ["_static"]
html_favicon = "_static/favicon.svg"
html_copy_source = False
html_show_sourcelink = False
exclude_patterns = ["_build"]
suppress_warnings = ["myst.header", "myst.xref_missing", "mystnb.unknown_mime_type", "misc.highlighting_failure"]
"""


#: The file a build leaves in its output folder: a later build may replace a folder holding it.
MARKER = ".course-site"


class SiteError(Exception):
    """The site cannot be built (a missing folder, or Sphinx failed)."""


@dataclass
class SiteReport:
    """What a build did: where it wrote, which lectures it executed or left unexecuted."""

    out: Path
    seconds: float
    executed: list[str] = field(default_factory=list)
    cached: list[str] = field(default_factory=list)
    not_executed: list[str] = field(default_factory=list)
    failed: dict[str, str] = field(default_factory=dict)  # lecture -> one-line summary


def site_root() -> Path:
    """The course folder: ``$COURSE_ROOT``, else the folder above the ``course_lib`` package."""
    env = os.environ.get("COURSE_ROOT")
    root = Path(env) if env else Path(__file__).resolve().parents[2]
    if not (root / "lectures").is_dir():
        raise SiteError(
            f"no lectures/ folder in {root}: run from a clone of the course or set COURSE_ROOT"
        )
    return root


def budget_of(nb: nbformat.NotebookNode) -> float:
    """A lecture's time budget in seconds (metadata ``course.time_budget_s``), 600 if unset."""
    return float(nb.metadata.get("course", {}).get("time_budget_s", 600))


def _age(then: dt.datetime, now: dt.datetime) -> str:
    """'3 hours', '2 days'...: how long before ``now`` the time ``then`` is."""
    seconds = max(0.0, (now - then).total_seconds())
    for unit, size in (("day", 86400), ("hour", 3600), ("minute", 60)):
        if seconds >= size:
            n = int(seconds // size)
            return f"{n} {unit}{'s' if n > 1 else ''}"
    return "less than a minute"


# matplotlib's animation player (``to_jshtml``) links Font Awesome 4 from a CDN for its buttons'
# icons: the site drops the link and draws the buttons with Unicode characters instead.
_FONT_AWESOME_LINK = re.compile(r"<link\b[^>]*font-awesome[^>]*>", re.IGNORECASE)
_ICONS = {  # characters every font has (no media-control symbols, which many fonts lack)
    "fa-minus": "\u2212",
    "fa-fast-backward": "|\u25c0",
    "fa-step-backward": "\u25c1",
    "fa-play fa-flip-horizontal": "\u25c0",
    "fa-pause": "||",
    "fa-play": "\u25b6",
    "fa-step-forward": "\u25b7",
    "fa-fast-forward": "\u25b6|",
    "fa-plus": "+",
}


def offline_html(html: str) -> str:
    """An HTML output with matplotlib's CDN Font Awesome replaced by Unicode button labels."""
    html = _FONT_AWESOME_LINK.sub("", html)
    for icon, char in _ICONS.items():
        html = html.replace(f'<i class="fa {icon}"></i>', f"<span>{char}</span>")
    return html


def offline_outputs(nb: nbformat.NotebookNode) -> nbformat.NotebookNode:
    """``nb`` with every ``text/html`` output passed through :func:`offline_html` (in place)."""
    for cell in nb.cells:
        for output in cell.get("outputs", []):
            data = output.get("data", {})
            if "text/html" in data:
                html = data["text/html"]
                html = "".join(html) if isinstance(html, list) else html
                data["text/html"] = offline_html(html)
    return nb


def _note(text: str, kind: str = "note") -> nbformat.NotebookNode:
    return nbformat.v4.new_markdown_cell(f":::{{{kind}}}\n{text}\n:::")


def _after_title(nb: nbformat.NotebookNode, cell: nbformat.NotebookNode) -> None:
    """Insert ``cell`` after the first markdown cell (the one holding the page's title)."""
    first = next((i for i, c in enumerate(nb.cells) if c.cell_type == "markdown"), -1)
    nb.cells.insert(first + 1, cell)


def lecture_page(
    source: Path,
    entry: cache.Executed | None,
    built_at: dt.datetime,
    failure: str | None = None,
) -> nbformat.NotebookNode:
    """The notebook of a lecture's page: its cached outputs (if any), their age, its reading;
    ``failure`` (the one-line summary of an execution that raised) marks the page as failed."""
    if failure is not None:
        nb = nbformat.read(source, as_version=4)
        _after_title(
            nb,
            _note(
                f"**Execution failed** when this page was built ({failure}): the page shows "
                "the lecture without its outputs.",
                "danger",
            ),
        )
    elif entry is None:
        nb = nbformat.read(source, as_version=4)
        _after_title(
            nb,
            _note(
                "**Not yet executed**: this page shows the lecture without its outputs. "
                "`course site` executes it (and caches the outputs) unless given `--no-execute`.",
                "warning",
            ),
        )
    else:
        nb = offline_outputs(nbformat.from_dict(copy.deepcopy(entry.notebook)))
        stamp = entry.executed_at.strftime("%Y-%m-%d %H:%M UTC")
        _after_title(
            nb,
            _note(
                f"Outputs computed on **{stamp}** ({_age(entry.executed_at, built_at)} before "
                f"this page was built); the run took {entry.seconds:.0f} s. "
                "Run the notebook yourself (`course lab`) to recompute them."
            ),
        )
    reading = reading_list(source.stem)
    if reading:
        items = "\n".join(f"- {item}" for item in reading)
        nb.cells.append(nbformat.v4.new_markdown_cell(f"## Reading\n\n{items}\n"))
    return nb


def lab_page(source: Path) -> nbformat.NotebookNode:
    """The notebook of a lab's page: the released student version, with how to work on it."""
    nb = nbformat.read(source, as_version=4)
    _after_title(
        nb,
        _note(
            "This is the student version of the lab, to read. Work on it in JupyterLab "
            f"(`course lab`, then open `labs/{source.parent.name}/{source.name}`); check it with "
            f"`course validate labs/{source.parent.name}/{source.name}`."
        ),
    )
    return nb


def _index(readme: str, lectures: list[str], labs: list[str]) -> str:
    toc_lectures = "\n".join(f"lectures/{name}" for name in lectures)
    toc_labs = "\n".join(f"labs/{name}" for name in labs)
    return (
        f"{readme.rstrip()}\n\n"
        f"```{{toctree}}\n:caption: Lectures\n:maxdepth: 1\n\n{toc_lectures}\n```\n\n"
        f"```{{toctree}}\n:caption: Labs\n:maxdepth: 1\n\n{toc_labs}\n```\n"
    )


def build_site(
    out: Path | None = None,
    root: Path | None = None,
    cache_dir: Path | None = None,
    execute: bool = True,
    run_id: str | None = None,
    log=print,
) -> SiteReport:
    """Build the course website into ``out`` (default ``course_output/site``).

    Args:
        out: output folder; its ``index.html`` is the syllabus.
        root: the course folder (default :func:`site_root`).
        cache_dir: executed lectures (default ``ROOT/course_output/executed``).
        execute: execute lectures with no fresh cached execution (and cache them); otherwise
            build their pages without outputs, marked "not yet executed".
        run_id: stamped on the lectures this build executes.
        log: called with one line of progress at a time.

    Returns:
        A :class:`SiteReport`.
    """
    start = time.perf_counter()
    root = Path(root) if root else site_root()
    default_out = root / "course_output" / "site"
    out = Path(out) if out else default_out
    check_out(out, legacy_ok=out.resolve() == default_out.resolve())
    cache_dir = Path(cache_dir) if cache_dir else root / "course_output" / "executed"
    lectures = sorted((root / "lectures").glob("*.ipynb"))
    labs = sorted((root / "labs").glob("*/*.ipynb"))
    if not lectures:
        raise SiteError(f"no lecture notebooks in {root / 'lectures'}")
    report = SiteReport(out=out, seconds=0.0)

    before = {s: cache.fresh(cache_dir, s) for s in lectures}
    failures: dict[Path, str] = {}
    if execute:
        entries = cache.get_all(
            cache_dir,
            lectures,
            lambda s: budget_of(nbformat.read(s, as_version=4)),
            run_id=run_id,
            any_run=True,
            on_executing=lambda s: log(f"executing {s.name} (not cached or changed)..."),
            failures=failures,
        )
    else:
        entries = before
    for source in lectures:
        name = source.stem
        if source in failures:
            report.failed[name] = failures[source]
            log(f"lecture failed: {failures[source]} (its page is marked as failed)")
        elif entries[source] is None:
            report.not_executed.append(name)
        elif (
            before[source] is not None and before[source].executed_at == entries[source].executed_at
        ):
            report.cached.append(name)
        else:
            report.executed.append(name)

    built_at = dt.datetime.now(dt.UTC)
    with tempfile.TemporaryDirectory(prefix="course-site-") as tmp:
        src = Path(tmp) / "src"
        (src / "lectures").mkdir(parents=True)
        (src / "labs").mkdir()
        (src / "conf.py").write_text(CONF.format(title=TITLE))
        shutil.copytree(mathjax_dir(), src / "_static" / "mathjax")
        (src / "_static" / "favicon.svg").write_text(FAVICON)
        readme = (
            (root / "README.md").read_text() if (root / "README.md").is_file() else f"# {TITLE}\n"
        )
        (src / "index.md").write_text(
            _index(readme, [s.stem for s in lectures], [s.stem for s in labs])
        )
        for source in lectures:
            page = lecture_page(source, entries[source], built_at, failures.get(source))
            nbformat.write(page, src / "lectures" / source.name)
        for source in labs:
            nbformat.write(lab_page(source), src / "labs" / source.name)
        log(f"building the site with Sphinx into {out}...")
        _sphinx(src, out, Path(tmp) / "doctrees")
    report.seconds = time.perf_counter() - start
    return report


def check_out(out: Path, legacy_ok: bool = False) -> None:
    """Raise :class:`SiteError` (one line) unless ``out`` is missing, empty, or a site build
    (it holds :data:`MARKER`; with ``legacy_ok``, a Sphinx build's ``.buildinfo`` will do)."""
    out = Path(out)
    if not out.exists():
        return
    if not out.is_dir():
        raise SiteError(f"--out {out} is a file, not a folder: choose a new or empty folder")
    if not any(out.iterdir()) or (out / MARKER).is_file():
        return
    if legacy_ok and (out / ".buildinfo").is_file() and (out / "index.html").is_file():
        return
    raise SiteError(
        f"--out {out} is not empty and is not a site built by `course site` (no {MARKER} in it): "
        "refusing to replace it; choose a new or empty folder"
    )


def _sphinx(src: Path, out: Path, doctrees: Path) -> None:
    """Run Sphinx's html builder; raise :class:`SiteError` with its messages if it fails."""
    import io

    from sphinx.application import Sphinx

    check_out(out, legacy_ok=True)  # checked by build_site too; never delete a stranger's folder
    if out.exists():
        shutil.rmtree(out)
    out.mkdir(parents=True)
    (out / MARKER).write_text("Built by `course site`; a later build replaces this folder.\n")
    warnings = io.StringIO()
    try:
        app = Sphinx(
            str(src),
            str(src),
            str(out),
            str(doctrees),
            "html",
            status=None,
            warning=warnings,
            freshenv=True,
            parallel=1,
        )
        app.build()
    except Exception as error:  # Sphinx wraps its failures in many exception types
        raise SiteError(f"Sphinx failed: {error}\n{warnings.getvalue()}") from error
    if app.statuscode:
        raise SiteError(f"Sphinx failed (status {app.statuscode}):\n{warnings.getvalue()}")
