"""Text that came from a user, shown as text (issue 26): the one way a page puts it in Markdown.

Streamlit renders the body of ``st.markdown``, ``st.error``/``warning``/``info``/``success``,
``st.caption``, ``st.toast``, ``st.write`` of a string, widget labels and ``help``, and
``st.metric``'s label and ``help`` as GitHub-flavoured Markdown, with ``$…$`` math (KaTeX),
colour and icon directives (``:red[…]``, ``:material/…:``), emoji short codes, and bare URLs
and e-mail addresses made links. A URL parameter, a text field, an uploaded file's name or
cell, or an error message that quotes one, put there as it is, can make every browser that
opens a shared link fetch an image from anywhere (``![x](http://host/a.png)``), show a link
(``[here](…)``, KaTeX's ``\\href``) or text the lecturer did not write. Streamlit escapes
HTML, so this is content injection, not script execution.

Three functions, for the three ways such text is shown:

* :func:`escape` — a value *within* our own Markdown, shown literally.
* :func:`message` — a message of ours or of the library that may quote user input (a
  :class:`~hansen_core.HansenError`, a URL parameter's problem): its `code` spans are kept,
  the rest is escaped.
* :func:`code_span` — a value shown verbatim as code (a file name).

``tests/test_safe.py`` scans ``app.py``, ``views/`` and ``hansen_app/`` for Markdown calls
whose text is not constant or built through these, and ``tests/browser/test_injection.py``
renders hostile texts through them in Chromium.
"""

from __future__ import annotations

import re

__all__ = ["escape", "message", "code_span", "WORD_JOINER"]

#: U+2060, invisible and no break opportunity: put into what Markdown recognises in the *text*
#: it has parsed, after the escapes are gone — a bare URL or ``www.`` or e-mail address
#: (GFM's autolinks), ``:name:`` (emoji, icons), ``:name[…]`` (directives), and the arrows
#: and relations Streamlit typesets between blanks (``->`` → "→", ``>=`` → "≥", ``--`` → "—").
WORD_JOINER = "\u2060"

# CommonMark allows any ASCII punctuation to be backslash-escaped and then shows it as it is.
# These start an inline construct anywhere in a line: escape, code, emphasis, strikethrough,
# link and image brackets, HTML and autolinks, entities, math, table cells, directive
# attributes. (">", "#", "+", "-", "=" and "1." only matter at the start of a line: _START.)
_INLINE = re.compile(r"([\\`*_~\[\]<&$|{}])")
_START = re.compile(r"^([#>+=-]|\d+(?=[.)]))")
_BREAKS = re.compile(r"[\r\n]+")
# A colon before a letter or a slash (http://, :red[, :smile:, :material/); www.; an @ before
# its domain.
_JOINED = re.compile(r"(?<=:)(?=\S)|(?i:(?<=www)(?=\.))|(?<=@)(?=\S)")
_TYPESET = re.compile(r"(?<!\S)(<->|->|<-|--|>=|<=|~=)(?!\S)")
# A code span of one backtick on each side whose text has none: kept by message().
_SPAN = re.compile(r"(?<!`)`[^`\r\n]+`(?!`)")


def _escape(text: str, at_start: bool) -> str:
    text = _BREAKS.sub(" ", text)
    if at_start:
        text = text.lstrip()  # four spaces would start a code block, which shows the escapes
    text = _TYPESET.sub(lambda m: WORD_JOINER.join(m.group()), text)
    text = _JOINED.sub(WORD_JOINER, _INLINE.sub(r"\\\1", text))
    if at_start:
        text = _START.sub(lambda m: m.group(1) + "\\" if m.group(1)[0].isdigit() else "\\" + m.group(1), text)
    return text


def escape(text: object) -> str:
    """``str(text)`` for Markdown that shows it as it is: no emphasis, link, image, HTML,
    math, directive, emoji, list or heading.

    The characters that start an inline construct get a backslash; a colon, ``www.`` and
    ``@`` get an invisible :data:`WORD_JOINER` where Markdown would make a link, emoji,
    icon or directive of the text, and between the characters of an arrow that Streamlit
    would typeset (``->``); line breaks become spaces (a blank line would end the
    paragraph) and leading blanks go (four would make a code block), so the result can go
    anywhere in a line of our Markdown. A character a block construct starts with
    (``#``, ``>``, ``-``, ``+``, ``=``, ``1.``) is escaped at the start of the text.

    Examples
    --------
    >>> escape("![x](http://host/a.png)")
    '!\\\\[x\\\\](http:\\u2060//host/a.png)'
    >>> escape("$x$ *b*")
    '\\\\$x\\\\$ \\\\*b\\\\*'
    """
    return _escape(str(text), at_start=True)


def message(text: object) -> str:
    """A message of ours or of the library (an exception's text) for Markdown: its code spans
    (`` `C numerator` ``) stay code, everything else is :func:`escape`-d.

    A message quotes a user's value with ``repr`` (``got '![x](…)'``); whatever it holds is
    either escaped or, where its backticks pair up, inside a code span, where Markdown shows
    it verbatim.
    """
    text = _BREAKS.sub(" ", str(text)).strip()
    out, end = [], 0
    for span in _SPAN.finditer(text):
        out.append(_escape(text[end:span.start()], at_start=not out))
        out.append(_defused_code(span.group()))
        end = span.end()
    out.append(_escape(text[end:], at_start=not out))
    return "".join(out)


def _defused_code(span: str) -> str:
    # Streamlit replaces ":material/" in the whole Markdown source, code spans included.
    return span.replace(":material/", f":{WORD_JOINER}material/")


def code_span(text: object) -> str:
    """``text`` as a Markdown code span, shown verbatim whatever it holds.

    Inside a code span Markdown, links, emphasis and ``$…$`` math are not interpreted. The
    fence is one backtick longer than the longest run of backticks in ``text``, and a
    space pads a text that starts or ends with a backtick (CommonMark, 6.1). Line breaks
    become spaces (a blank line would end the paragraph).
    """
    text = _BREAKS.sub(" ", str(text))
    fence = "`" * (max((len(run) for run in re.findall(r"`+", text)), default=0) + 1)
    pad = " " if text.startswith("`") or text.endswith("`") or not text.strip() else ""
    return _defused_code(f"{fence}{pad}{text}{pad}{fence}")
