"""Helpers for the real-browser (Playwright) tests.

Import them in a test module as::

    from helpers import wait_for_app_idle, assert_no_streamlit_exception

(``tests/browser/conftest.py`` puts this directory on ``sys.path``.)
"""

from __future__ import annotations

APP_IDLE_SELECTOR = '[data-testid="stApp"][data-test-script-state="notRunning"]'
EXCEPTION_SELECTOR = '[data-testid="stException"]'


def wait_for_app_idle(page, timeout_ms: int = 30_000, expect_selector: str | None = None) -> None:
    """Wait until the Streamlit script run has finished.

    Right after a click the app may still read ``notRunning`` before the
    rerun starts, so for a rerun pass ``expect_selector`` (something that
    only appears once the result is there); it is awaited first, then the
    idle state.
    """
    if expect_selector is not None:
        page.wait_for_selector(expect_selector, state="visible", timeout=timeout_ms)
    page.wait_for_selector(APP_IDLE_SELECTOR, state="attached", timeout=timeout_ms)


def assert_no_streamlit_exception(page) -> None:
    """Fail if the app shows a Streamlit exception box (st.exception / uncaught error)."""
    boxes = page.locator(EXCEPTION_SELECTOR)
    n = boxes.count()
    if n:
        texts = []
        for i in range(n):
            try:
                texts.append(boxes.nth(i).inner_text(timeout=2_000))
            except Exception as exc:  # pragma: no cover - best effort for the message
                texts.append(f"<could not read text: {exc}>")
        raise AssertionError(
            f"{n} Streamlit exception element(s) on the page:\n" + "\n---\n".join(texts)
        )
