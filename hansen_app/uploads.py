"""Files people upload: the size limit, and their names shown safely in Markdown
(:func:`hansen_app.safe.code_span`).

The library reads files of any size (:func:`hansen_core.read_data_csv`); the dashboard,
which takes files from anyone on a shared server, limits them here. One number,
:data:`UPLOAD_LIMIT_MB`, is given to ``st.file_uploader(max_upload_size=...)`` (the
browser refuses a larger file with its own message), is checked again by the page on the
bytes it receives, and is the ``server.maxUploadSize`` of ``.streamlit/config.toml``
(the server's cap on any upload; a test keeps the two equal). The browser counts a MB as
10⁶ bytes (Streamlit's uploader counts 1024² on Windows), so the page counts 10⁶ too.
"""

from __future__ import annotations

from .safe import code_span

__all__ = ["UPLOAD_LIMIT_MB", "UPLOAD_LIMIT_BYTES", "size_problem", "code_span"]

#: Largest data CSV accepted from a browser, in MB (a 2000-sample data CSV is about 0.2 MB).
UPLOAD_LIMIT_MB = 5
UPLOAD_LIMIT_BYTES = UPLOAD_LIMIT_MB * 1_000_000


def size_problem(name: str, size: int) -> str | None:
    """The message for an upload of ``size`` bytes above the limit (Markdown), or None."""
    if size <= UPLOAD_LIMIT_BYTES:
        return None
    return (f"{code_span(name)} is {size:,} bytes; the limit is {UPLOAD_LIMIT_MB} MB "
            f"({UPLOAD_LIMIT_BYTES:,} bytes).")

