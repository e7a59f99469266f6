"""User text is shown as text (issue 26): :mod:`hansen_app.safe`, and a scan of the page code
for Markdown built from anything else (the exports' text cells: tests/test_io.py).

The real renderer is the oracle of ``tests/browser/test_injection.py``; here the escapes are
checked as strings, and the scan reads ``app.py``, ``views/`` and ``hansen_app/`` with
:mod:`ast`.
"""

from __future__ import annotations

import ast
import re
from pathlib import Path

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from hansen_app.safe import WORD_JOINER, code_span, escape, message

ROOT = Path(__file__).resolve().parent.parent

HOSTILE = ["![x](http://127.0.0.1:9/a.png)", "[here](http://127.0.0.1:9/l)", r"$\href{http://127.0.0.1:9/k}{k}$",
           "<img src=http://127.0.0.1:9/i.png>", "http://127.0.0.1:9/auto www.example.com a@example.com",
           ":red[red] :material/home: :smile:", "*em* _u_ ~~s~~ `code` &amp;", "# head", "> quote",
           "- item", "12) item", "    code", "a | b", "x\\y", "one\n\n# two", "a -> b >= c ~= d -- e"]


def _shown(markdown: str) -> str:
    """What CommonMark shows of text made only of :func:`escape`'s output: the escapes gone."""
    return re.sub(r"\\(.)", r"\1", markdown).replace(WORD_JOINER, "")


def _inline_unescaped(markdown: str) -> list[str]:
    """The characters that start an inline construct and are not backslash-escaped."""
    return re.findall(r"(?<!\\)(?:\\\\)*([`*_~\[\]<&$|{}])", markdown)


# ---------------------------------------------------------------- the helper


@pytest.mark.parametrize("text", HOSTILE, ids=range(len(HOSTILE)))
def test_escape_shows_the_text_and_leaves_no_construct(text):
    out = escape(text)
    assert _shown(out) == re.sub(r"[\r\n]+", " ", text).lstrip()
    assert not _inline_unescaped(out)
    assert "\n" not in out
    assert not re.match(r"[#>+=-]|\d+[.)]| ", out)  # no block starts (heading, quote, list, code)
    assert not re.search(r"(?i)https?://|www\.|@\w|:\w", out)  # no autolink, emoji, icon, directive
    assert not re.search(r"(?<!\S)(<->|->|<-|--|>=|<=|\\?~=)(?!\S)", out)  # no arrow Streamlit typesets


@settings(max_examples=300, deadline=None)
@given(st.text(alphabet=st.sampled_from(list("ab :/@.w$`*_~[]()<>&|{}#!\\-+=1\n ")), max_size=40))
def test_escape_keeps_every_character(text):
    out = escape(text)
    assert _shown(out) == re.sub(r"[\r\n]+", " ", text).lstrip()
    assert not _inline_unescaped(out)


def test_message_keeps_our_code_spans_and_escapes_the_quoted_value():
    text = "`C numerator` must be numbers separated by commas, got '![x](http://h/a.png)'"
    out = message(text)
    assert out.startswith("`C numerator` must be numbers separated by commas, got '!\\[x\\]")
    assert "](http:" + WORD_JOINER + "//h/a.png)'" in out
    # a value whose backticks pair up is a code span: shown verbatim
    assert message("got '`![x](http://h)`'") == "got '`![x](http://h)`'"
    # an unpaired backtick and a double fence are escaped, not code
    assert message("got 'a`b' ``c``") == "got 'a\\`b' \\`\\`c\\`\\`"
    assert message("line\n\n# two") == "line # two"
    assert message(ValueError("# x")) == "\\# x"


def test_code_spans_defuse_streamlits_icon_replacement():
    # Streamlit replaces ":material/" in the whole source, code spans included (the fences:
    # tests/test_uploads.py)
    assert code_span(":material/home:") == f"`:{WORD_JOINER}material/home:`"
    assert message("`:material/home:` x") == f"`:{WORD_JOINER}material/home:` x"


def test_uploads_reexports_the_one_code_span():
    from hansen_app import uploads
    assert uploads.code_span is code_span


# ---------------------------------------------------------------- the scan of the page code

#: Calls whose text Streamlit renders as Markdown (and ``help=`` of any call; ``text=`` of a
#: progress bar, the label of a metric).
SINKS = {"markdown", "warning", "error", "info", "success", "caption", "toast", "write", "metric", "spinner",
         "progress"}
HELPERS = {"escape", "message", "code_span"}
#: Builtins whose result is a number.
NUMERIC_CALLS = {"len", "int", "float", "round", "abs", "sum", "min", "max"}
#: Names and attributes that are counts wherever they stand (``result.n_iter``, ``live.starts``).
COUNTS = {"n", "n_iter", "nfev", "runs", "starts", "converged", "resamples", "limit", "failed", "done", "total",
          "iteration", "iterations", "identifications"}
#: Texts that are ours, by file and expression (a call as ``name(…)``): built from our
#: constants, registry labels and numbers, never from a URL value, a field, a file or an
#: exception's text.
OURS = {
    ("app.py", "page.title"): "the titles of PAGES",
    ("views/experiment.py", "figures.time_note(…)"): "numbers and a fixed phrase",
    ("views/your_data.py", "figures.time_note(…)"): "numbers and a fixed phrase",
    ("hansen_app/live.py", "figures.time_note(…)"): "numbers and a fixed phrase",
    ("hansen_app/sidebar.py", "lines"): "numbers and registry names; the exception goes through message()",
    ("hansen_app/live.py", "walked.note"): "the step mode's notes: numbers and parameter names",
    ("hansen_app/live.py", "result.message"): "optimizer.STATUS_MESSAGES",
    ("hansen_app/live.py", "result.interval_note"): "optimizer.assess_uncertainty's notes",
    ("hansen_app/live.py", "warning"): "the result's warnings: diagnostics' texts and numbers",
    ("hansen_app/live.py", "boot.note"): "the bootstrap's note: numbers",
    ("hansen_app/live.py", "blocked"): "why Run is off: the pages' constant (views/identification.py)",
    ("hansen_app/live.py", "off"): "why Run is off: the pages' constant (views/identification.py)",
    ("hansen_app/live.py", "boot.noise.describe(…)"): "the noise model: numbers",
    ("hansen_app/display.py", "check.label"): "the checks' labels",
    ("hansen_app/diagrams.py", "svg"): "our prerendered diagrams (unsafe_allow_html)",
    ("hansen_app/diagrams.py", "name"): "the FIGURES labels, HTML-escaped, as the scroll region's name",
    ("hansen_app/state.py", "refused"): "_commit_number's message: our label and numbers",
    ("hansen_app/widgets.py", "markdown"): "explain(): every caller passes a constant",
    ("hansen_app/live.py", "about[0]"): "the page's own caption (views/identification.py CAPTION), a constant",
    ("hansen_app/state.py", "_GONE.get(…)"): "the pages' own constant messages for a result no longer kept",
    ("hansen_app/validation_view.py", "drawn.verdict"): "the validation verdict (Validation.summary)",
    ("hansen_app/validation_view.py", "drawn.caption"): "the verdict's lines and figures.validation_caption: numbers",
    ("hansen_app/surface_view.py", "surface_caption(…)"): "figures.surface_caption: numbers and names",
    ("views/compare.py", "uses"): "checks.study_settings_note",
    ("views/compare.py", "ignored"): "checks.study_settings_note",
    ("views/compare.py", "note"): "the stopped study's note: counts",
    ("views/compare.py", "refusal_note(…)"): "the estimators' refusals: numbers",
    ("views/monte_carlo.py", "uses"): "checks.study_settings_note",
    ("views/monte_carlo.py", "ignored"): "checks.study_settings_note",
    ("views/monte_carlo.py", "note"): "the stopped study's note: counts",
    ("views/monte_carlo.py", "refusal_note(…)"): "the estimators' refusals: numbers",
    ("views/monte_carlo.py", "study_size(…)"): "counts",
    ("views/monte_carlo.py", "planned.refusal(…)"): "studies.Plan.refusal: numbers and our words",
    ("views/compare.py", "planned.refusal(…)"): "studies.Plan.refusal: numbers and our words",
    ("views/compare.py", "planned.duration(…)"): "studies.Plan.duration: numbers",
    ("hansen_app/studies.py", "_pace_text(…)"): "a study's pace: numbers",
    ("hansen_app/studies.py", "shared"): "how many studies share the workers: numbers",
    ("views/experiment.py", "record.parameter_labels[i]"): "the nonlinearity registry's labels",
    ("views/experiment.py", "poles.caption(…)"): "checks.LoopPoles.caption: numbers",
    ("views/overview.py", "lesson.story"): "the lessons (hansen_app/lessons.py)",
    ("views/overview.py", "lesson.title"): "the lessons (hansen_app/lessons.py)",
    ("views/overview.py", "result.message"): "optimizer.STATUS_MESSAGES",
    ("views/your_data.py", "too_large"): "uploads.size_problem: the name through code_span",
    ("hansen_app/studies.py", "label"): "a study's label: the pages' constants (LABEL, NOISES)",
}


def _is_sink(func: ast.expr) -> str | None:
    """The sink's name if ``func`` (a call's function) renders Markdown: ``st.error``,
    ``col.metric``, ``STATUS_BOX.get(status, st.warning)``, ``(st.success if ok else st.warning)``."""
    if isinstance(func, ast.Attribute) and func.attr in SINKS:
        return func.attr
    if isinstance(func, (ast.Name, ast.Call, ast.IfExp, ast.Subscript)):
        for node in ast.walk(func):
            if isinstance(node, ast.Attribute) and node.attr in SINKS and getattr(node.value, "id", None) == "st":
                return node.attr
            if isinstance(node, ast.Name) and node.id == "STATUS_BOX":
                return "status box"
    return None


def _numeric_spec(spec: ast.expr | None) -> bool:
    if not isinstance(spec, ast.JoinedStr) or not spec.values:
        return False
    last = spec.values[-1]
    return isinstance(last, ast.Constant) and bool(re.search(r"[eEfFgGdn%xXob,]$", str(last.value)))


def _key(expr: ast.expr) -> str:
    return f"{ast.unparse(expr.func)}(…)" if isinstance(expr, ast.Call) else ast.unparse(expr)


class _Scan:
    """The parts of a text that are neither constant, nor a number, nor through
    :mod:`hansen_app.safe`, nor in :data:`OURS` (whose entries it uses are kept in ``used``)."""

    def __init__(self) -> None:
        self.used: set[tuple[str, str]] = set()

    def unsafe(self, expr: ast.expr, file: str) -> list[str]:
        if isinstance(expr, ast.Constant):
            return []
        if isinstance(expr, ast.JoinedStr):
            return [bad for part in expr.values if isinstance(part, ast.FormattedValue)
                    and not _numeric_spec(part.format_spec) for bad in self.unsafe(part.value, file)]
        if isinstance(expr, ast.BinOp) and isinstance(expr.op, (ast.Add, ast.Mult)):
            return self.unsafe(expr.left, file) + self.unsafe(expr.right, file)
        if isinstance(expr, ast.IfExp):
            return self.unsafe(expr.body, file) + self.unsafe(expr.orelse, file)
        if isinstance(expr, ast.Name) and (expr.id.isupper() or expr.id in COUNTS):
            return []  # a module constant of ours, a count
        if isinstance(expr, ast.Attribute) and expr.attr in COUNTS:
            return []
        if isinstance(expr, ast.Subscript) and getattr(expr.value, "id", "").isupper():
            return []  # a registry's label, METHOD_LABELS[m]
        if isinstance(expr, ast.Subscript) and getattr(expr.slice, "value", None) in COUNTS:
            return []  # options["iterations"]
        if isinstance(expr, ast.Call):
            name = expr.func.attr if isinstance(expr.func, ast.Attribute) else getattr(expr.func, "id", None)
            if name in HELPERS or name in NUMERIC_CALLS:
                return []
            if name == "join" and isinstance(expr.func.value, ast.Constant) and len(expr.args) == 1:
                arg = expr.args[0]
                items = arg.elt if isinstance(arg, (ast.GeneratorExp, ast.ListComp)) else arg
                return self.unsafe(items, file)
        if (file, _key(expr)) in OURS:
            self.used.add((file, _key(expr)))
            return []
        return [ast.unparse(expr)]


def _texts(call: ast.Call, sink: str | None) -> list[ast.expr]:
    texts = [kw.value for kw in call.keywords if kw.arg == "help"]
    if sink == "metric":
        texts += call.args[:1] + [kw.value for kw in call.keywords if kw.arg == "label"]
    elif sink == "progress":
        texts += call.args[1:2] + [kw.value for kw in call.keywords if kw.arg == "text"]
    elif sink is not None:
        texts += list(call.args) + [kw.value for kw in call.keywords if kw.arg == "body"]
    return texts


def page_files(root: Path = ROOT) -> list[Path]:
    return [root / "app.py", *sorted((root / "views").glob("*.py")), *sorted((root / "hansen_app").glob("*.py"))]


def unsafe_markdown(root: Path = ROOT, scan: _Scan | None = None) -> list[str]:
    """``file:line: sink(… text …)`` of every Markdown call with a text not known to be safe."""
    scan = scan or _Scan()
    found = []
    for path in page_files(root):
        file = path.relative_to(root).as_posix()
        calls = sorted((n for n in ast.walk(ast.parse(path.read_text(encoding="utf-8")))
                        if isinstance(n, ast.Call)), key=lambda n: (n.lineno, n.col_offset))
        for node in calls:
            sink = _is_sink(node.func)
            found += [f"{file}:{node.lineno}: {sink or 'help'}(… {bad} …)"
                      for text in _texts(node, sink) for bad in scan.unsafe(text, file)]
    return found


def test_no_markdown_of_unescaped_text():
    scan = _Scan()
    found = unsafe_markdown(scan=scan)
    assert not found, ("Markdown built from text that may come from a user; pass it through "
                       "hansen_app.safe (escape, message, code_span), or if it is ours, add it to "
                       "OURS with why:\n" + "\n".join(found))
    assert not set(OURS) - scan.used, f"entries of OURS nothing needs: {sorted(set(OURS) - scan.used)}"


def test_the_scan_finds_what_it_looks_for(tmp_path):
    """Its power: each way of showing user text unescaped is found, and nothing else."""
    (tmp_path / "views").mkdir()
    (tmp_path / "hansen_app").mkdir()
    (tmp_path / "app.py").write_text("for p in problems:\n    st.warning(p)\n")
    (tmp_path / "views" / "page.py").write_text(
        "st.error(f'{exc}')\nst.error(str(exc))\ncol.caption(f'Not checked: {error}', icon='x')\n"
        "st.markdown(f'{name}: {n:d} samples')\nst.metric('x', 1, help=reason)\n"
        "STATUS_BOX.get(s, st.warning)(text)\n(st.success if ok else st.warning)(text)\n"
        "st.caption(', '.join(f'{k} {v:.1e}' for k, v in d.items()))\nst.text_input('x', help=f'{h}')\n"
        "st.error(safe.message(exc))\nst.error(f'{escape(name)}: {n:.0f} of {len(x)}')\nst.info('constant')\n"
        "st.caption(', '.join(f'{LABELS[m]} {v:.1e}' for m, v in d.items()))\nst.info(f'{r.n_iter} {A}')\n")
    (tmp_path / "hansen_app" / "x.py").write_text("container.error(refused)\nst.toast(t)\nst.write(x)\n")
    found = unsafe_markdown(tmp_path)
    assert [f.split(": ", 1)[0] for f in found] == [
        "app.py:2", *(f"views/page.py:{n}" for n in range(1, 10)),
        "hansen_app/x.py:1", "hansen_app/x.py:2", "hansen_app/x.py:3"], found  # page_files' order


#: Exception texts formatted into a string that is not shown as it is: where it is shown, the
#: string goes through message() as a whole.
COMPOSED = {("hansen_app/settings.py", "why"): "the URL problems, shown through message() by app.py"}


def exception_texts(root: Path = ROOT, used: set | None = None) -> list[str]:
    """``file:line: text`` of an exception's text (a name bound by ``except … as``) put into an
    f-string or ``str()`` outside :mod:`hansen_app.safe` (or ``html.escape``): the scan above
    sees a Markdown call's own text, this one the strings built before it (the sidebar's lines)."""
    used = set() if used is None else used
    found = []
    for path in page_files(root):
        file = path.relative_to(root).as_posix()
        for handler in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            if not isinstance(handler, ast.ExceptHandler) or not handler.name:
                continue
            covered = {id(n) for call in ast.walk(handler) if isinstance(call, ast.Call)
                       and getattr(call.func, "attr", getattr(call.func, "id", None)) in HELPERS
                       for n in ast.walk(call)}
            for node in ast.walk(handler):
                parts = ([v.value for v in node.values if isinstance(v, ast.FormattedValue)]
                         if isinstance(node, ast.JoinedStr) else node.args
                         if isinstance(node, ast.Call) and getattr(node.func, "id", None) == "str" else [])
                for part in parts:
                    if id(part) in covered or not any(isinstance(n, ast.Name) and n.id == handler.name
                                                      for n in ast.walk(part)):
                        continue
                    if (file, handler.name) in COMPOSED:
                        used.add((file, handler.name))
                        continue
                    found.append(f"{file}:{node.lineno}: {ast.unparse(node)[:80]}")
    return found


def test_no_exception_text_is_formatted_unescaped():
    used: set = set()
    found = exception_texts(used=used)
    assert not found, "an exception's text outside hansen_app.safe:\n" + "\n".join(found)
    assert used == set(COMPOSED), f"entries of COMPOSED nothing needs: {sorted(set(COMPOSED) - used)}"


def test_the_exception_scan_finds_what_it_looks_for(tmp_path):
    (tmp_path / "views").mkdir()
    (tmp_path / "hansen_app").mkdir()
    (tmp_path / "app.py").write_text(
        "try:\n    x()\nexcept E as exc:\n    lines = [f'invalid: {exc}']\n"          # 4: flagged
        "try:\n    x()\nexcept E as exc:\n    note = 'No: ' + str(exc)\n"              # 8: flagged
        "try:\n    x()\nexcept E as exc:\n    lines = [f'invalid: {message(exc)}']\n"  # safe
        "try:\n    x()\nexcept E as exc:\n    page = f'<p>{html.escape(str(exc))}</p>'\n"  # safe
        "try:\n    x()\nexcept E as exc:\n    raise F(f'{type(exc).__name__}') from exc\n")  # 20: flagged
    assert [f.split(": ", 1)[0] for f in exception_texts(tmp_path)] == ["app.py:4", "app.py:8", "app.py:20"]
