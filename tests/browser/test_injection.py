"""A shared link or an uploaded file never puts its own content on the page (issue 26).

A second local server stands in for a foreign host. Every page is opened from a link whose
values are Markdown that would fetch an image from it (``![x](…)``), link to it (``[…](…)``,
KaTeX's ``\\href``, a bare URL), or colour and icon text; a field gets such an entry (its
error also goes into the checks' tooltips), and the Your-data page a file named so and a file
whose cell holds an image. The page must show each value as text (its
characters, once :data:`hansen_app.safe.WORD_JOINER` is taken out), make no request outside
its own origin (``page.on("request")``, and the foreign server's own log) and show no link,
image or frame pointing outside it. The first test renders :mod:`hansen_app.safe`'s output in
Streamlit itself, the oracle of its escapes.
"""

from __future__ import annotations

import http.server
import json
import random
import re
import threading
from pathlib import Path
from typing import ClassVar
from urllib.parse import urlencode

import pytest

from helpers import (ALERT_CONTENT, ALERT_SELECTOR, SIDEBAR_LINK_SELECTOR, assert_no_streamlit_exception,
                     download, page_errors, run_identification, serve, set_slider_to_min, wait_for_app_idle)

from hansen_app.safe import WORD_JOINER
from hansen_core import ExperimentSettings, simulate, write_data_csv
from tools.browser import free_port

UPLOADER = 'input[type="file"]'
SIDEBAR = '[data-testid="stSidebar"]'
#: Where a message of ours may put a user's text: alerts, captions, Markdown, tooltips, the sidebar.
MESSAGES = (f'{ALERT_SELECTOR}, [data-testid="stCaptionContainer"], [data-testid="stMarkdownContainer"], '
            f'{SIDEBAR}')

# The elements and attributes through which a page loads or links something.
_OUTSIDE_JS = """() => {
  const here = location.origin, out = [];
  const check = (el, url) => {
    if (!url) return;
    let u; try { u = new URL(url, location.href); } catch (e) { return; }
    if (u.protocol === 'data:' || u.protocol === 'blob:' || u.protocol === 'about:') return;
    if (u.origin !== here) out.push(`${el.tagName.toLowerCase()} ${u.href}`);
  };
  document.querySelectorAll('a[href], area[href]').forEach(el => check(el, el.getAttribute('href')));
  document.querySelectorAll('img[src], iframe[src], video[src], audio[src], source[src], embed[src]')
    .forEach(el => check(el, el.getAttribute('src')));
  document.querySelectorAll('link[href]').forEach(el => check(el, el.getAttribute('href')));
  document.querySelectorAll('[srcset]').forEach(el => check(el, el.getAttribute('srcset').split(' ')[0]));
  return out;
}"""


class _Recorder(http.server.BaseHTTPRequestHandler):
    hits: ClassVar[list[str]]  # a list of its own in each server's subclass (the fixture)

    def do_GET(self):  # http.server's name
        type(self).hits.append(self.path)
        self.send_response(200)
        self.send_header("Content-Type", "image/png")
        self.end_headers()

    def log_message(self, *args):  # quiet
        pass


@pytest.fixture(scope="module")
def foreign():
    """``(base URL, list of paths it was asked for)`` of a server on another local port."""
    handler = type("Handler", (_Recorder,), {"hits": []})
    server = http.server.ThreadingHTTPServer(("127.0.0.1", free_port()), handler)
    thread = threading.Thread(target=server.serve_forever, daemon=True)
    thread.start()
    try:
        yield f"http://127.0.0.1:{server.server_address[1]}", handler.hits
    finally:
        server.shutdown()
        server.server_close()
        thread.join(10)


@pytest.fixture(autouse=True)
def _no_hits_yet(foreign):
    foreign[1].clear()  # one test's hits are not the next one's


def payloads(host: str) -> dict[str, str]:
    """Values that Markdown would make an image, a link, KaTeX's link, a bare link, HTML and
    coloured text of; none holds a blank or a comma (a coefficient's message quotes its first
    item)."""
    return {"image": f"![x]({host}/image.png)", "link": f"[here]({host}/link)",
            "katex": f"$\\href{{{host}/katex}}{{k}}$", "bare": f"{host}/bare", "html": f"<img/src={host}/h.png>",
            "directive": ":red[red]:material/home::smile:"}


def _quoted(value: str) -> str:
    """What a message quotes of ``value``: its ``repr`` (a backslash doubled), the first 30 characters."""
    return repr(value)[1:31]


def _watch(page, base: str) -> list[str]:
    """The requests the page makes outside ``base``'s origin, as they happen."""
    outside: list[str] = []

    def on_request(request):
        if re.match(r"^(https?|wss?)://", request.url) and not re.match(
                rf"^(https?|wss?)://{re.escape(base.split('://', 1)[1])}(/|$)", request.url):
            outside.append(request.url)
    page.on("request", on_request)
    return outside


def _normal(text: str) -> str:
    return " ".join(text.replace(WORD_JOINER, "").split())


def _shown(page) -> str:
    """The text of every message on the page, the invisible word joiners taken out."""
    return " ".join(_normal(t) for t in page.locator(MESSAGES).all_inner_texts())


def _assert_nothing_from_outside(page, outside: list[str], hits: list[str]) -> None:
    page.wait_for_timeout(500)  # an image the last render asked for
    assert outside == [], f"requests outside the page's origin: {outside}"
    assert hits == [], f"the foreign server was asked for {hits}"
    links = page.evaluate(_OUTSIDE_JS)
    assert links == [], f"links or sources outside the page's origin: {links}"
    assert page.locator(f"{ALERT_SELECTOR} .katex, {SIDEBAR} .katex").count() == 0, "math in a message"
    assert_no_streamlit_exception(page)


# ---------------------------------------------------------------- the helper in Streamlit

ORACLE_APP = '''
import json, sys
sys.path.insert(0, {root!r})
import streamlit as st
from hansen_app.safe import code_span, escape, message
for i, text in enumerate(json.loads({cases!r})):
    with st.container(key=f"escape_{{i}}"):
        st.markdown(escape(text))
    with st.container(key=f"message_{{i}}"):
        st.error("Prefix: " + message(text))
    with st.container(key=f"code_{{i}}"):
        st.caption(code_span(text))
'''


def _oracle_cases(host: str) -> list[str]:
    fixed = [*payloads(host).values(), "*em* _u_ **b** ~~s~~ ~t~ &amp; &lt;b&gt;", "# head", "> quote",
             "- item", "12) item", "+ x", "=== x", "    code", "a | b", "x\\y \\$ \\\\", "$$x^2$$",
             f"[x]: {host}/ref\n[x]", "line\n\n# two", f"<{host}/auto>", f"[^1]\n\n[^1]: {host}/note",
             "\\(x^2\\) \\[y\\]", "***", "{#id} :::note", "HTTPS://X.ORG WWW.x.org mailto:a@b.co"]
    rng = random.Random(26)
    alphabet = list("ab :/@.w$`*_~[]()<>&|{}#!\\-+=1\n ")
    return fixed + ["".join(rng.choice(alphabet) for _ in range(rng.randint(1, 30))) for _ in range(40)]


@pytest.fixture(scope="module")
def oracle(tmp_path_factory, foreign):
    cases = _oracle_cases(foreign[0])
    root = tmp_path_factory.mktemp("oracle")
    app = root / "oracle_app.py"
    app.write_text(ORACLE_APP.format(root=str(Path(__file__).resolve().parents[2]), cases=json.dumps(cases)))
    for base in serve(app, root):
        yield base, cases


def test_streamlit_shows_the_helpers_output_as_the_text(page, oracle, foreign):
    base, cases = oracle
    outside = _watch(page, base)
    page.goto(base)
    wait_for_app_idle(page, 60_000, expect_selector=f".st-key-code_{len(cases) - 1}")
    wrong = []
    for i, text in enumerate(cases):
        for kind, prefix in (("escape", ""), ("message", "Prefix: "), ("code", "")):
            box = page.locator(f".st-key-{kind}_{i}")
            shows, want = _normal(box.inner_text()), _normal(prefix + text)
            if kind == "message":  # its code spans are kept: their backticks are not shown
                shows, want = _normal(shows.replace("`", "")), _normal(want.replace("`", ""))
            tags = box.evaluate("""b => Array.from(b.querySelectorAll('*')).map(e => e.tagName.toLowerCase())
                                    .filter(t => !['div', 'p', 'span', 'code', 'svg', 'path'].includes(t))""")
            if shows != want or tags or (kind == "escape" and box.locator("code").count()):
                wrong.append(f"{kind} {text!r}: shows {shows!r}, elements {tags}")
    assert not wrong, "\n".join(wrong)
    _assert_nothing_from_outside(page, outside, foreign[1])


# ---------------------------------------------------------------- crafted links, every page

def _links(host: str) -> list[tuple[str, dict[str, str], str | None, list[str]]]:
    """(page path, query, button to press or None, values the page must show as text)."""
    p = payloads(host)
    return [
        ("", {"a": p["image"], "b": p["link"], "w": p["katex"], "seed": p["directive"]}, None,
         [p["image"], p["link"], p["katex"], p["directive"]]),
        ("experiment", {"c_num": p["image"], "a": p["bare"]}, None, [p["image"], p["bare"]]),
        ("experiment", {"c_den": p["katex"]}, None, [p["katex"]]),
        ("identification", {"l_num": p["link"]}, None, [p["link"]]),
        ("identification", {"l_den": p["html"]}, None, [p["html"]]),
        ("your_data", {"p0_num": p["image"]}, None, [p["image"]]),
        ("monte_carlo", {"mc_sigma2": p["image"]}, ".st-key-mc_run button", [p["image"]]),
        ("compare", {"c_num": p["link"]}, ".st-key-cmp_run button", [p["link"]]),
    ]


LINK_IDS = ["overview", "experiment-image", "experiment-katex", "identification-link",
            "identification-html", "your-data", "monte-carlo-levels", "compare"]


@pytest.mark.parametrize("case", range(len(LINK_IDS)), ids=LINK_IDS)
def test_a_crafted_link_shows_its_values_as_text(page, streamlit_server, foreign, case):
    path, query, button, values = _links(foreign[0])[case]
    outside = _watch(page, streamlit_server)
    page.goto(f"{streamlit_server}/{path}?{urlencode(query)}")
    wait_for_app_idle(page, 90_000, expect_selector=SIDEBAR_LINK_SELECTOR)
    if button:
        page.locator(button).click()
        wait_for_app_idle(page, 60_000, expect_selector=ALERT_CONTENT["error"])
    _assert_nothing_from_outside(page, outside, foreign[1])
    shown = _shown(page)
    for value in values:
        assert _quoted(value) in shown, f"{value!r} is not shown as text: {shown[:3000]}"
    assert page_errors(page) == [], page.errors


def test_a_crafted_field_entry_shows_as_text_also_in_the_checks_tooltips(page, streamlit_server, foreign):
    """An entry typed into a field, after valid settings: the page keeps the last valid
    experiment and says why each check is "not checked" in the error, a caption and the
    metrics' tooltips (Markdown too)."""
    image = payloads(foreign[0])["image"]
    outside = _watch(page, streamlit_server)
    page.goto(f"{streamlit_server}/experiment")
    wait_for_app_idle(page, 90_000, expect_selector='[data-testid="stMetric"]')
    field = page.locator(".st-key-w_c_num input")
    field.fill(image)
    field.press("Enter")
    wait_for_app_idle(page, 60_000, expect_selector=ALERT_CONTENT["error"])
    tips = []
    icons = page.locator('[data-testid="stMetric"] [data-testid="stTooltipHoverTarget"]')
    for i in range(icons.count()):
        icons.nth(i).hover()
        tip = page.locator('[data-testid="stTooltipContent"]').last
        tip.wait_for(state="visible", timeout=5_000)
        tips.append(_normal(tip.inner_text()))
    _assert_nothing_from_outside(page, outside, foreign[1])
    assert sum(_quoted(image) in t for t in tips) >= 2, tips  # the checks that could not be made
    assert _quoted(image) in _shown(page)
    assert page_errors(page) == [], page.errors


# ---------------------------------------------------------------- a crafted upload

def test_a_crafted_upload_shows_its_name_and_cells_as_text(page, streamlit_server, foreign):
    host, hits = foreign
    image = payloads(host)["image"]
    outside = _watch(page, streamlit_server)
    page.goto(f"{streamlit_server}/your_data?{urlencode({'p0_num': image})}")
    wait_for_app_idle(page, 90_000, expect_selector='[data-testid="stFileUploaderDropzone"]')

    name = f"![x]({host}/name.png).csv"
    good = write_data_csv(simulate(ExperimentSettings(n=300))).encode()
    page.locator(UPLOADER).set_input_files({"name": name, "mimeType": "text/csv", "buffer": good})
    wait_for_app_idle(page, 60_000, expect_selector="text=300 samples")
    _assert_nothing_from_outside(page, outside, hits)
    shown = _shown(page)
    assert f"{name}: 300 samples" in shown, shown
    assert _quoted(image) in shown, shown  # P0's numerator from the link, in the factors' error

    cell = f"![x]({host}/c)"
    bad = f"r1,r2,u,y,[l]({host}/h)\n" + "0,0,0,0,1\n" * 5 + f"0,0,0,{cell},1\n" + "0,0,0,0,1\n" * 30
    page.locator(UPLOADER).set_input_files({"name": f"[l]({host}/n).csv", "mimeType": "text/csv",
                                            "buffer": bad.encode()})
    wait_for_app_idle(page, 60_000, expect_selector=f"{ALERT_SELECTOR} >> text=line 7")
    _assert_nothing_from_outside(page, outside, hits)
    shown = _shown(page)
    assert f"[l]({host}/n).csv: line 7" in shown and repr(cell) in shown, shown
    assert page_errors(page) == [], page.errors


# ---------------------------------------------------------------- exports

def test_the_settings_json_of_a_run_starts_no_formula(page, streamlit_server, foreign, tmp_path):
    """L = (z + 0)/z is the filter 1 written so that a spreadsheet would see "+1, 0" as a
    formula; the JSON export says "'+1, 0"."""
    outside = _watch(page, streamlit_server)
    page.goto(f"{streamlit_server}/identification?{urlencode({'l_num': '+1, 0', 'l_den': '1, 0'})}")
    wait_for_app_idle(page, 90_000, expect_selector=SIDEBAR_LINK_SELECTOR)
    set_slider_to_min(page, "pause per iteration (s)")
    message = run_identification(page)
    assert message.is_visible()
    _, path = download(page, "Settings and result JSON", tmp_path)
    settings = json.loads(path.read_text())["settings"]
    assert settings["l_num"] == "'+1, 0" and settings["l_den"] == "1, 0", settings
    _assert_nothing_from_outside(page, outside, foreign[1])
