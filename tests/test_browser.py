"""The course as a student meets it, in a real browser: Debian's Chromium, headless, via Playwright.

1. The site (``course site``): every page loads without a console error and references nothing
   remote; lecture pages show their figures and play their animations; maths is typeset by the
   bundled MathJax; search finds "Bellman"; nothing of ``solutions/`` is published.
2. JupyterLab started by ``course lab`` (as root, token, loopback): lab 1 with its answers filled
   in, Run All, the test cells' per-check lines appear; after saving, ``course validate`` gives
   the points the notebook shows.
3. A feedback-like page (nbconvert's HTML of a lab) renders its maths with every non-local
   request blocked, once its CDN MathJax is replaced by the bundled one.

Screenshots go to ``course_output/screenshots/``. The site is built from the executed-lecture
cache: lectures that the lecture tests of this session (or an earlier run) executed are reused;
the fixture executes only the missing ones, sharing the work with the lecture tests
(:func:`course_lib.site.cache.get_all`).
"""

from __future__ import annotations

import asyncio
import concurrent.futures
import contextlib
import functools
import http.server
import re
import secrets
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

import nbformat
import pytest

from course_lib.site import cache
from course_lib.site.build import budget_of, build_site
from course_lib.site.mathjax import offline_mathjax

ROOT = Path(__file__).resolve().parents[1]
SHOTS = ROOT / "course_output" / "screenshots"
CACHE = ROOT / "course_output" / "executed"
LAB = "lab01_returns"

pytestmark = pytest.mark.slow


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.fixture
def page(browser):
    context = browser.new_context(viewport={"width": 1280, "height": 900})
    page = context.new_page()
    page.errors = []
    page.on(
        "console",
        lambda m: (
            page.errors.append(f"{m.text} ({m.location.get('url')})") if m.type == "error" else None
        ),
    )
    page.on("pageerror", lambda e: page.errors.append(str(e)))
    yield page
    context.close()


@pytest.fixture(scope="session")
def site(testrun_uid):
    """The site built from the cache (executing missing lectures), served on 127.0.0.1.

    Built once per test session into ``course_output/site-tests/``: a pytest-xdist worker that
    finds it built by another worker of the same session (its ``.run_id``) reuses it.
    """
    from filelock import FileLock

    out = ROOT / "course_output" / "site-tests"
    marker = out / ".run_id"
    out.parent.mkdir(parents=True, exist_ok=True)
    # First the lectures, sharing them with the lecture tests and the other worker (no lock held
    # meanwhile, so that no worker waits idle), then one Sphinx build per session.
    start = time.perf_counter()
    cache.get_all(
        CACHE,
        lecture_sources(),
        lambda source: budget_of(nbformat.read(source, as_version=4)),
        run_id=testrun_uid,
    )
    print(f"lectures ready in {time.perf_counter() - start:.1f} s")
    with FileLock(str(out.parent / "site-tests.lock")):
        if not (marker.is_file() and marker.read_text() == testrun_uid):
            start = time.perf_counter()
            report = build_site(out, run_id=testrun_uid, log=lambda line: print(line, flush=True))
            print(
                f"site built in {time.perf_counter() - start:.1f} s: {len(report.cached)} "
                f"lectures from the cache, {len(report.executed)} executed"
            )
            marker.write_text(testrun_uid)
    handler = functools.partial(http.server.SimpleHTTPRequestHandler, directory=str(out))
    handler.log_message = lambda *args: None
    server = http.server.ThreadingHTTPServer(("127.0.0.1", 0), handler)
    threading.Thread(target=server.serve_forever, daemon=True).start()
    yield out, f"http://127.0.0.1:{server.server_address[1]}"
    server.shutdown()


def lecture_sources() -> list[Path]:
    return sorted((ROOT / "lectures").glob("*.ipynb"))


def cached_outputs(source: Path) -> tuple[int, int]:
    """(figures, animations) among the cached outputs of a lecture."""
    entry = cache.fresh(CACHE, source)
    figures = animations = 0
    for cell in entry.notebook.cells:
        for output in cell.get("outputs", []):
            data = output.get("data", {})
            figures += "image/png" in data
            html = data.get("text/html", "")
            animations += "Animation(" in ("".join(html) if isinstance(html, list) else html)
    return figures, animations


def test_site_references_nothing_remote_and_nothing_hidden(site):
    out, _ = site
    remote = re.compile(
        r"<script[^>]*\ssrc=[\"']?(https?:)?//|<link[^>]*\shref=[\"']?(https?:)?//"
        r"|url\(\s*[\"']?(https?:)?//|@import\s+[\"']?(url\()?[\"']?(https?:)?//",
        re.IGNORECASE,
    )
    pages = list(out.rglob("*.html")) + list(out.rglob("*.css"))
    assert len(pages) > len(lecture_sources())
    found = {str(p.relative_to(out)): remote.findall(p.read_text()) for p in pages}
    assert not {k: v for k, v in found.items() if v}, "remote scripts, styles or fonts"
    for path in out.rglob("*.html"):
        text = path.read_text()  # nothing of solutions/: no solution, no hidden test
        assert "BEGIN HIDDEN TESTS" not in text and "BEGIN SOLUTION" not in text, path
    assert (out / "labs" / f"{LAB}.html").is_file()


def test_every_page_loads_without_console_errors(site, page):
    out, url = site
    failed = {}
    for path in sorted(out.rglob("*.html")):
        relative = path.relative_to(out).as_posix()
        page.errors.clear()
        response = page.goto(f"{url}/{relative}", wait_until="networkidle")
        if response.status != 200 or page.errors:
            failed[relative] = (response.status, list(page.errors))
    assert not failed, failed


def test_lecture_pages_show_figures_play_animations_and_typeset_maths(site, page):
    out, url = site
    for source in lecture_sources():
        figures, animations = cached_outputs(source)
        assert figures > 0, f"{source.name}: its cached outputs hold no figure"
        page.goto(f"{url}/lectures/{source.stem}.html", wait_until="networkidle")
        assert "Outputs computed on" in page.inner_text("body"), source.name
        count_shown = (
            "Array.from(document.querySelectorAll('img')).filter("
            "i => i.complete && i.naturalWidth > 0 && !i.closest('.animation')).length"
        )
        from playwright.sync_api import TimeoutError as PlaywrightTimeout

        with contextlib.suppress(PlaywrightTimeout):  # a busy machine decodes images late
            page.wait_for_function(f"({count_shown}) >= {figures}", timeout=30_000)
        shown = page.evaluate(count_shown)
        assert shown >= figures, f"{source.name}: {shown} of {figures} figures shown"
        players = page.locator(".animation")
        assert players.count() == animations, source.name
        for k in range(animations):
            image = players.nth(k).locator("img").first
            before = image.get_attribute("src")
            players.nth(k).locator("button[title='Play']").click()
            page.wait_for_timeout(600)
            players.nth(k).locator("button[title='Pause']").click()
            assert image.get_attribute("src") != before, f"{source.name}: animation {k} still"
        if "$" in source.read_text():
            page.wait_for_selector("mjx-container", timeout=20_000)
            assert page.locator("mjx-container svg").count() > 0, f"{source.name}: no maths"
            assert page.locator("mjx-merror").count() == 0, f"{source.name}: a TeX error"
        if source.stem == "02_value_iteration":
            SHOTS.mkdir(parents=True, exist_ok=True)
            page.screenshot(path=str(SHOTS / "site_02_value_iteration.png"))


def test_search_finds_bellman(site, page):
    _, url = site
    page.goto(f"{url}/search.html?q=Bellman", wait_until="networkidle")
    page.wait_for_selector("#search-results ul.search li", timeout=30_000)
    hits = page.locator("#search-results ul.search li a").all_inner_texts()
    links = page.eval_on_selector_all(
        "#search-results ul.search li a", "as => as.map(a => a.getAttribute('href'))"
    )
    assert any("02_value_iteration" in link for link in links), (hits, links)


# --- JupyterLab ---------------------------------------------------------------------------


def answered_lab(dest: Path) -> Path:
    """Lab 1 as released, with the reference answers filled in, at ``dest/labs/LAB/LAB.ipynb``."""
    from tests.submissions import answered_release

    released = nbformat.read(ROOT / "labs" / LAB / f"{LAB}.ipynb", as_version=4)
    solution = nbformat.read(ROOT / "solutions" / LAB / f"{LAB}.ipynb", as_version=4)
    path = dest / "labs" / LAB / f"{LAB}.ipynb"
    path.parent.mkdir(parents=True)
    nbformat.write(answered_release(released, solution), path)
    return path


@pytest.fixture(scope="module")
def jupyterlab(tmp_path_factory):
    """``course lab`` on a course folder with no solutions/, as root, on 127.0.0.1 with a token."""
    tmp_path = tmp_path_factory.mktemp("jupyterlab")
    notebook = answered_lab(tmp_path / "course")
    port, token = free_port(), secrets.token_hex(16)
    env = {
        "COURSE_ROOT": str(tmp_path / "course"),
        "HOME": str(tmp_path / "home"),
        "PATH": "/usr/bin:/bin",  # not an activated shell: `course lab` finds its own bin
        "SHELL": "/bin/bash",
        "JUPYTER_CONFIG_DIR": str(tmp_path / "jupyter-config"),
        "COURSE_PROGRESS": "0",
        "MPLBACKEND": "Agg",
    }
    log = (tmp_path / "jupyterlab.log").open("w")
    server = subprocess.Popen(
        [
            str(Path(sys.executable).parent / "course"),
            "lab",
            "--no-browser",
            "--allow-root",
            "--ip",
            "127.0.0.1",
            f"--port={port}",
            f"--IdentityProvider.token={token}",
            "--LabApp.news_url=None",
            "--LabApp.check_for_updates_class=jupyterlab.NeverCheckForUpdate",
        ],
        env=env,
        stdout=log,
        stderr=subprocess.STDOUT,
    )
    url = f"http://127.0.0.1:{port}"
    deadline = time.monotonic() + 90
    while time.monotonic() < deadline:
        if server.poll() is not None:
            raise RuntimeError((tmp_path / "jupyterlab.log").read_text())
        with socket.socket() as s:
            if s.connect_ex(("127.0.0.1", port)) == 0:
                break
        time.sleep(0.5)
    else:
        raise RuntimeError("JupyterLab did not start within 90 s")
    yield url, token, notebook
    server.terminate()
    server.wait(timeout=30)
    log.close()


def test_jupyterlab_run_all_shows_the_checks_and_validate_agrees(jupyterlab, page):
    url, token, notebook = jupyterlab
    SHOTS.mkdir(parents=True, exist_ok=True)
    page.goto(f"{url}/lab/tree/labs/{LAB}/{LAB}.ipynb?token={token}")
    page.wait_for_selector(".jp-NotebookPanel .jp-Cell", timeout=120_000)
    # JupyterLab may ask which kernel to start (its kernel list can arrive after the notebook).
    select = page.locator(".jp-Dialog button.jp-mod-accept")
    try:
        select.wait_for(timeout=5_000)
        select.click()
    except Exception:  # playwright's TimeoutError: no dialog, the notebook's kernel started
        pass
    page.wait_for_selector(".jp-Notebook-ExecutionIndicator[data-status='idle']", timeout=60_000)
    page.locator(".lm-MenuBar-item", has_text=re.compile(r"^Run$")).click()
    page.locator(".lm-Menu-item", has_text=re.compile(r"^Run All Cells")).click()
    # Done when every code cell shows an execution count ("[7]:", not "[*]:" or "[ ]:").
    deadline, prompts = time.monotonic() + 240, []
    while time.monotonic() < deadline:
        prompts = page.locator(".jp-CodeCell .jp-InputPrompt").all_text_contents()
        if prompts and all(re.fullmatch(r"\[\d+\]:", p.strip()) for p in prompts):
            break
        page.wait_for_timeout(1000)
    else:
        page.screenshot(path=str(SHOTS / "jupyterlab_lab01_timeout.png"))
        raise AssertionError(f"Run All did not finish in 240 s: prompts {prompts}")
    n_code = len(prompts)
    text = page.locator(".jp-NotebookPanel").text_content()
    assert "[PASS]" in text and "[FAIL]" not in text, text[-2000:]
    assert "Traceback" not in text and "NotImplementedError" not in text
    page.locator(".jp-CodeCell").nth(n_code - 1).scroll_into_view_if_needed()
    page.screenshot(path=str(SHOTS / "jupyterlab_lab01_run_all.png"))
    page.keyboard.press("Control+s")
    page.wait_for_function(
        "() => !document.querySelector('.jp-NotebookPanel-notebook') || "
        "!document.title.startsWith('*')",
        timeout=30_000,
    )

    # The points each test cell shows (its last output, a number), as saved by JupyterLab.
    deadline = time.monotonic() + 30
    shown = {}
    while time.monotonic() < deadline and len(shown) < 4:
        try:
            saved = nbformat.read(notebook, as_version=4)
        except ValueError:  # caught mid-save (CI read an empty file): read it again
            time.sleep(0.5)
            continue
        shown = {}
        for cell in saved.cells:
            grade = cell.metadata.get("nbgrader", {})
            results = [o for o in cell.get("outputs", []) if o.output_type == "execute_result"]
            if grade.get("grade") and results:
                shown[grade["grade_id"]] = float(results[-1].data["text/plain"])
        time.sleep(0.5)
    assert shown and all(points > 0 for points in shown.values()), shown

    result = subprocess.run(
        [str(Path(sys.executable).parent / "course"), "validate", str(notebook)],
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert result.returncode == 0, result.stderr
    validated = {
        m.group(1): float(m.group(2))
        for m in re.finditer(r"^(\w+)\s+([\d.]+) / [\d.]+", result.stdout, re.MULTILINE)
    }
    assert {k: validated.get(k) for k in shown} == shown, result.stdout


def test_jupyterlab_terminal_finds_course(jupyterlab):
    """A terminal of the server (a login shell: /etc/profile resets PATH) runs this `course`."""
    import json
    import urllib.request

    from tornado.websocket import websocket_connect

    url, token, _ = jupyterlab
    request = urllib.request.Request(
        f"{url}/api/terminals", method="POST", headers={"Authorization": f"token {token}"}
    )
    with urllib.request.urlopen(request, timeout=30) as response:
        name = json.loads(response.read())["name"]

    async def run(command: str) -> str:
        ws_url = url.replace("http", "ws", 1) + f"/terminals/websocket/{name}?token={token}"
        ws = await websocket_connect(ws_url)
        await ws.write_message(json.dumps(["stdin", f"{command}; echo END-OF-$((6*7))\r"]))
        seen = ""
        while "END-OF-42" not in seen:
            message = await ws.read_message()
            if message is None:
                break
            kind, *content = json.loads(message)
            if kind == "stdout":
                seen += content[0]
        ws.close()
        return seen

    # In a thread of its own: Playwright's sync API holds this thread's event loop.
    with concurrent.futures.ThreadPoolExecutor(1) as pool:
        seen = pool.submit(asyncio.run, asyncio.wait_for(run("command -v course"), 60)).result()
    assert str(Path(sys.executable).parent / "course") in seen, seen


# --- Feedback page with the network off -----------------------------------------------------


def lab_html(tmp_path: Path) -> str:
    """nbconvert's HTML of lab 1 (what nbgrader's feedback is built on): maths via a CDN."""
    from nbconvert import HTMLExporter

    nb = nbformat.read(ROOT / "labs" / LAB / f"{LAB}.ipynb", as_version=4)
    html, _ = HTMLExporter(template_name="lab").from_notebook_node(nb)
    assert re.search(r"<script[^>]+src=\"https://[^\"]*mathjax", html, re.IGNORECASE)
    return html


def render_offline(page, path: Path, wait_ms: int) -> int:
    """Open ``path`` with every non-local request blocked; return the typeset formulas."""
    page.route(
        "**/*",
        lambda route: (
            route.continue_()
            if route.request.url.startswith(("file://", "http://127.0.0.1"))
            else route.abort()
        ),
    )
    page.goto(path.as_uri(), wait_until="load")
    try:
        page.wait_for_selector("mjx-container svg", timeout=wait_ms)
    except Exception:  # playwright's TimeoutError: nothing typeset
        return 0
    return page.locator("mjx-container").count()


def nbgrader_feedback() -> str:
    """A feedback page made by nbgrader itself (its documentation's sample, nbgrader 0.9)."""
    import nbgrader

    sample = "docs/source/user_guide/feedback/bitdiddle/ps1/problem1.html"
    return (Path(nbgrader.__file__).parent / sample).read_text()


@pytest.mark.parametrize("source", ["nbconvert_lab01", "nbgrader_feedback"])
def test_feedback_page_typesets_maths_with_the_network_off(source, tmp_path, browser):
    html = lab_html(tmp_path) if source == "nbconvert_lab01" else nbgrader_feedback()
    cdn, local = tmp_path / "cdn.html", tmp_path / "feedback.html"
    cdn.write_text(html)
    local.write_text(offline_mathjax(html))
    body = html[html.index("<body") :]
    at_least = max(1, body.count("$") // 4)  # formulas: $...$ pairs, $$...$$ as well
    context = browser.new_context()
    try:
        assert render_offline(context.new_page(), cdn, 5_000) == 0  # the CDN page: raw LaTeX
        page = context.new_page()
        typeset = render_offline(page, local, 30_000)
        assert typeset >= at_least, (typeset, at_least)
        assert page.locator("mjx-merror").count() == 0
        SHOTS.mkdir(parents=True, exist_ok=True)
        page.screenshot(path=str(SHOTS / f"feedback_offline_maths_{source}.png"))
    finally:
        context.close()
