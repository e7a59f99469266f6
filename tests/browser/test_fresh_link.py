"""A shared link is the first request a fresh server sees: it must open the page inside the
router (app.py), with the dashboard's navigation and the link's settings.

The page scripts live in ``views/``, not ``pages/``: Streamlit serves a ``pages/`` folder next
to the main script as its own navigation, and on a fresh server it did so for a deep link
until app.py had run once — the sidebar listed the raw file names ("app", "compare", …) and
the router's URL handling never ran. This module has its own server (module scope), so the
link below is that server's first request.
"""

from __future__ import annotations

from playwright.sync_api import expect

from helpers import SIDEBAR_LINK_SELECTOR, wait_for_app_idle, widget


def test_a_deep_link_to_a_fresh_server_opens_inside_the_router(page, streamlit_server):
    page.goto(f"{streamlit_server}/experiment?a=0.3")
    wait_for_app_idle(page, 90_000, expect_selector=SIDEBAR_LINK_SELECTOR)
    links = page.locator(SIDEBAR_LINK_SELECTOR)
    names = [links.nth(i).inner_text().strip() for i in range(links.count())]
    assert any("Overview" in n for n in names) and not any(n == "app" for n in names), names
    expect(widget(page, "w_a").locator("input").first).to_have_value("0.3000", timeout=10_000)
