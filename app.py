"""Hansen scheme dashboard: the router and the common frame.

Run with ``streamlit run app.py --server.address 127.0.0.1``.
"""

import streamlit as st

from hansen_app import memory, pace, safe, state
from hansen_app.compute import LARGE_N
from hansen_app.display import page_style, projector_on, projector_toggle
from hansen_app.startup import preload_components, start_warm_up, warming_up
from hansen_app.sidebar import summary

pace.pace()  # a session that floods reruns waits, not the class (hansen_app.pace)
turn = pace.turn()  # and then its turn: the sessions that ran least go first (hansen_app.pace)
try:
    memory.tune()  # large arrays are mmapped, so freeing them gives the memory back (hansen_app.memory)
    state.init()
    if state.group("experiment").n > LARGE_N:  # a run of minutes gives way to the class (hansen_app.pace)
        pace.lower_priority()
    # In projector mode the sidebar starts closed: its 300 px go to the charts of the back row.
    # An emoji, not a Material icon: Streamlit's frontend fetches a Material favicon from
    # fonts.gstatic.com, and the dashboard must not reach outside the machine.
    st.set_page_config(page_title="Hansen scheme · closed-loop identification", page_icon="🔁",
                       layout="wide", initial_sidebar_state="collapsed" if projector_on() else "auto")
    page_style()

    # One flat list, in the order of a lesson (learn, identify, study): st.navigation's sections
    # put their headings inside the list, which screen readers and axe-core read as a broken list
    # ("list", "listitem": serious, on every page).
    PAGES = [
        st.Page("views/overview.py", title="Overview", icon=":material/school:", default=True),
        st.Page("views/experiment.py", title="Experiment", icon=":material/tune:"),
        st.Page("views/identification.py", title="Identification", icon=":material/query_stats:"),
        st.Page("views/your_data.py", title="Your data", icon=":material/upload_file:"),
        st.Page("views/monte_carlo.py", title="Monte Carlo", icon=":material/scatter_plot:"),
        st.Page("views/compare.py", title="Compare methods", icon=":material/compare:"),
    ]
    page = st.navigation(PAGES)

    with st.sidebar:
        st.markdown(f"**You are on:** {page.title}")
        projector_toggle()
        summary()
        for problem in st.session_state.get(state.URL_PROBLEMS, []):
            st.warning(safe.message(problem))  # it quotes the URL's value (hansen_app.safe)
        warm_note = st.empty()  # emptied after the page if the page's run loaded the kernel itself
        if warming_up():  # started below, after the first page is drawn
            warm_note.caption(":material/hourglass_top: The compiled sample loop loads in the background "
                              "once this page is drawn (a first start after an install compiles it: several "
                              "seconds). A run started meanwhile loads it itself, or waits while it "
                              "compiles.")
        preload_components()  # a result's components, once the page is drawn: a first result only draws

    state.sync_url()  # widgets commit in on_change, before this run: also pages that st.stop() early
    try:
        page.run()
    finally:
        # After the page (also one that st.stop()s), not before, and a second later still
        # (startup.WARM_UP_DELAY_S): loading the kernel holds the GIL for about 0.7 s from numba's
        # disk cache (seconds when it compiles), and a cold server's first page, which needs no
        # kernel to be drawn, was drawn that much later. A page that runs the loop first loads it
        # itself.
        start_warm_up()
        if not warming_up():  # the page's run loaded it (or the warm-up ended meanwhile): no stale note
            warm_note.empty()
    state.sync_url()  # values a widget clamped during the run
    if state.group("experiment").n > LARGE_N:  # a large experiment's arrays go back to the system now
        memory.release()
finally:
    turn.leave()
