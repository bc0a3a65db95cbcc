"""The real book: every chapter of _quarto.yml built at smoke scale, and the browser check
of it. (Its own file, run first (tests/conftest.py), so that under pytest-xdist its minutes
of chapters pass while the other worker runs the experiment tests whose results it shares.)"""

from __future__ import annotations

import json
import os
import re
import shlex
import socket
import subprocess
import sys
import time
import urllib.request
import uuid

import nbformat
import pytest
from book_testing import ROOT, build_mod, check_mod, chromium_or_skip, run_build

pytestmark = pytest.mark.book


@pytest.fixture(scope="module")
def smoke_book(tmp_path_factory, smoke_results):
    """The real book at smoke scale, built once: (project, folder). It shares the smoke
    experiment tests' result cache (:func:`conftest.smoke_results`), as a reader's
    ``make book`` shares data-synth/cache with the experiments run before it."""
    if not (ROOT / "gensss" / "experiments" / "method.py").is_file():
        pytest.skip("gensss.experiments.method (chapter 1's computation) not written yet")
    tmp = tmp_path_factory.mktemp("smoke")
    _, rep = run_build("--project", str(ROOT), "--out", str(tmp / "_book"),
                       "--cache", str(tmp / "cache"), "--renderer", "nbconvert",
                       env={"GENSSS_RESULT_CACHE": str(smoke_results)})
    assert rep["warnings"] == []
    return build_mod.load_project(ROOT), tmp / "_book"


def test_real_book_smoke(smoke_book):
    """Every chapter of _quarto.yml at smoke scale: figures, captions, no warnings."""
    project, out = smoke_book
    assert (out / "index.html").is_file() and (out / "reproduce.html").is_file()
    for ch in project.chapters:
        if not ch.is_notebook:
            continue
        page = (out / ch.page).read_text()
        n_fig = sum(1 for c in nbformat.read(ch.path, as_version=4).cells
                    if c.cell_type == "code" and "#| label: fig-" in c.source)
        assert len(re.findall(r'<img[^>]+src="data:image/png;base64,', page)) >= n_fig
        for k in range(1, n_fig + 1):
            assert f"Figure {ch.number}.{k}:" in page
        assert "scale: <b>smoke</b>" in page
        # Nothing a chapter writes to stderr reaches the reader: chapter 12 showed tqdm's
        # "IProgress not found" warning (pooch, imported with pyvista's examples, imports
        # tqdm.auto in a kernel without ipywidgets).
        executed = nbformat.read(out.parent / "cache" / f"{ch.stem}.ipynb", as_version=4)
        stderr = [o.text for c in executed.cells if c.cell_type == "code" for o in c.outputs
                  if o.output_type == "stream" and o.name == "stderr"]
        assert stderr == [], f"{ch.rel} writes to stderr: {stderr}"
        # No f-string placeholder left unformatted in the prose a chapter writes (chapter
        # 12 printed "{lg['shadow_rays']} shadow rays": a line of its f-string lacked the f)
        prose = [o.data["text/markdown"] for c in executed.cells if c.cell_type == "code"
                 for o in c.outputs if "text/markdown" in o.get("data", {})]
        for text in prose:
            text = re.sub(r"\$[^$]*\$|`[^`]*`", "", text)  # maths and code may hold braces
            left = re.findall(r"\{[A-Za-z_][\w.]*(?:\[[^\]]*\])*(?:![rsa])?(?::[^{}]*)?\}", text)
            assert left == [], f"{ch.rel} leaves {left} unformatted"


def test_browser_check_passes_on_smoke_book(smoke_book):
    """make check-book on the smoke book: every page loads clean (screenshots: see below)."""
    chromium = chromium_or_skip()
    _, out = smoke_book
    # Full-page screenshots of 14 long pages cost ~12 s here; the next test takes its own.
    problems, n = check_mod.check_site(out, chromium, screenshots=False)
    assert problems == []
    assert n == len(list(out.glob("*.html"))) >= 14


def _jupyter_chapter(base: str, token: str, path: str, timeout: float = 300) -> list[list[dict]]:
    """Run a notebook's code cells in a running Jupyter server as JupyterLab's "Run All"
    does (a session on the notebook, its cells' sources as written, over the kernel's
    websocket); the display outputs of each code cell, in order."""
    import websocket

    req = urllib.request.Request(f"{base}/api/sessions", method="POST", data=json.dumps(
        {"path": path, "type": "notebook", "name": "", "kernel": {"name": "python3"}}).encode(),
        headers={"Authorization": f"token {token}", "Content-Type": "application/json"})
    kernel = json.loads(urllib.request.urlopen(req, timeout=60).read())["kernel"]["id"]
    ws = websocket.create_connection(f"{base.replace('http', 'ws')}/api/kernels/{kernel}/"
                                     f"channels?token={token}", timeout=timeout)
    outputs, session = [], uuid.uuid4().hex
    try:
        for cell in nbformat.read(ROOT / "book" / path, as_version=4).cells:
            if cell.cell_type != "code":
                continue
            mid = uuid.uuid4().hex
            ws.send(json.dumps({"header": {"msg_id": mid, "msg_type": "execute_request",
                                           "session": session, "username": "", "version": "5.3"},
                                "parent_header": {}, "metadata": {}, "channel": "shell",
                                "content": {"code": cell.source, "silent": False,
                                            "store_history": True, "user_expressions": {},
                                            "allow_stdin": False, "stop_on_error": True}}))
            shown = []
            while True:
                m = json.loads(ws.recv())
                if m["parent_header"].get("msg_id") != mid:
                    continue
                if m["msg_type"] in ("display_data", "execute_result"):
                    shown.append(m["content"]["data"])
                elif m["msg_type"] == "error":
                    raise AssertionError(f"{path} raised in Jupyter: {m['content']['ename']}: "
                                         f"{m['content']['evalue']}")
                elif m["msg_type"] == "status" and m["content"]["execution_state"] == "idle":
                    break
            outputs.append(shown)
    finally:
        ws.close()
    return outputs


def test_a_chapter_run_in_jupyter_gives_the_builds_figures(smoke_book, smoke_results, tmp_path):
    """`make lab`'s promise, run: a Jupyter server started with the environment and root of
    `make lab`'s command line (the server JupyterLab runs in; its front end adds no
    execution of its own) runs a chapter to the same figures, tables and text, byte for byte,
    as the build's kernel did."""
    pytest.importorskip("jupyter_server", reason="the test extra holds jupyter_server")
    pytest.importorskip("websocket", reason="websocket-client comes with jupyter_server")
    dry = subprocess.run(["make", "-n", "-B", "lab", "SCALE=smoke"], cwd=ROOT, text=True,
                         capture_output=True, check=True).stdout
    line = next(line for line in dry.splitlines() if "jupyter lab" in line)
    prefix, _, options = line.partition(" .venv/bin/jupyter lab ")
    # The variables as the shell gives them to `jupyter lab` (PYTHONPATH=...${PYTHONPATH:+...})
    names = [w.split("=", 1)[0] for w in shlex.split(prefix)]
    shown = subprocess.run(["bash", "-c", f"{prefix} {shlex.quote(sys.executable)} -c "
                            "'import json, os; print(json.dumps(dict(os.environ)))'"],
                           text=True, capture_output=True, check=True).stdout
    env = {k: v for k, v in json.loads(shown).items() if k in names}
    assert set(names) == set(env) >= {"GENSSS_SCALE", "PYTHONPATH", "MPLBACKEND"}, line
    root = re.search(r"--ServerApp\.root_dir=(\S+)", options).group(1)
    assert (ROOT / root).resolve() == (ROOT / "book").resolve()
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    token = "gensss-test"
    # The smoke book's result cache: the chapter's numbers are looked up, as in the build.
    env = dict(os.environ, **env, GENSSS_RESULT_CACHE=str(smoke_results),
               JUPYTER_PLATFORM_DIRS="1", JUPYTER_RUNTIME_DIR=str(tmp_path / "runtime"))
    server = subprocess.Popen(
        [sys.executable, "-m", "jupyter_server", f"--ServerApp.root_dir={ROOT / root}",
         f"--ServerApp.port={port}", "--ServerApp.ip=127.0.0.1", "--no-browser",
         f"--IdentityProvider.token={token}", "--allow-root"],
        env=env, cwd=ROOT, stdout=subprocess.DEVNULL, stderr=(log := open(tmp_path / "log", "w")))
    base = f"http://127.0.0.1:{port}"
    try:
        for _ in range(600):
            try:
                urllib.request.urlopen(f"{base}/api/status?token={token}", timeout=2)
                break
            except OSError:
                assert server.poll() is None, (tmp_path / "log").read_text()
                time.sleep(0.1)
        _, out = smoke_book
        for chapter in ("03-reparameterization.ipynb", "10-homogeneous.ipynb"):
            built = nbformat.read(out.parent / "cache" / chapter, as_version=4)
            want = [[o.get("data", {}) for o in c.outputs
                     if o.output_type in ("display_data", "execute_result")]
                    for c in built.cells if c.cell_type == "code"]
            got = _jupyter_chapter(base, token, chapter)
            assert sum(len(o) for o in want) >= 3, f"{chapter}: too little to compare"
            for n, (g, w) in enumerate(zip(got, want, strict=True)):
                for kind in ("image/png", "text/markdown", "text/html", "text/plain"):
                    assert [o.get(kind) for o in g] == [o.get(kind) for o in w], \
                        f"{chapter}, code cell {n + 1}: {kind} differs from the build"
    finally:
        server.terminate()
        server.wait(30)
        log.close()
