"""Tests of hansen_app.compute: cached experiments that are shared, read-only, and not kept
alive by what a session holds after its script run (issue 15: bounded memory)."""

from __future__ import annotations

import dataclasses
import gc
import weakref
from pathlib import Path

import numpy as np
import pytest
from streamlit.testing.v1 import AppTest

from hansen_app import compute, downloads
from hansen_app.settings import Settings

APP = str(Path(__file__).resolve().parent.parent / "app.py")

pytestmark = pytest.mark.usefixtures("clear_streamlit_caches")


def _arrays(obj, seen=None):
    """Every ndarray reachable through the dataclass fields of ``obj``."""
    seen = set() if seen is None else seen
    if id(obj) in seen:
        return
    seen.add(id(obj))
    if isinstance(obj, np.ndarray):
        yield obj
    elif dataclasses.is_dataclass(obj) and not isinstance(obj, type):
        for f in dataclasses.fields(obj):
            yield from _arrays(getattr(obj, f.name), seen)


def test_a_cached_experiment_is_shared_and_every_array_in_it_is_read_only():
    s = Settings()
    prepared = compute.prepare(s.experiment, s.factors)
    assert compute.prepare(s.experiment, s.factors) is prepared  # one object, not a copy per call
    arrays = list(_arrays(prepared))
    assert len(arrays) == 11  # r1, r2, u, y, r, e, v, p, mode, α, β
    assert all(not a.flags.writeable for a in arrays)
    with pytest.raises(ValueError, match="read-only"):
        prepared.beta[0] = 1.0


def test_a_weakly_held_experiment_is_not_kept_alive_and_comes_back_the_same():
    s = Settings()
    prepared = compute._prepared(s.experiment, s.factors)
    first_csv = downloads.experiment_csv(compute.weakly(prepared))()
    build = downloads.experiment_csv(compute.weakly(prepared))
    alive = weakref.ref(prepared)
    del prepared
    gc.collect()
    assert alive() is None  # the download button's callable did not keep it
    assert build() == first_csv  # prepared again from its settings and seed: the same file


def test_the_pages_download_buttons_keep_no_experiment_alive(monkeypatch):
    """Streamlit keeps a download button's callable as long as the session, a closed one
    too (its media file manager; AppTest has none, so the callables are kept here as it
    would). With the Experiment page's and a finished run's buttons kept, and the caches
    emptied, the experiment must be gone."""
    import streamlit as st
    from streamlit.delta_generator import DeltaGenerator

    kept = []
    original = DeltaGenerator.download_button

    def recording(self, label, data, *args, **kwargs):
        if callable(data):
            kept.append(data)
        return original(self, label, data, *args, **kwargs)

    monkeypatch.setattr(DeltaGenerator, "download_button", recording)
    monkeypatch.setattr(st, "download_button", lambda *a, **k: recording(st._main, *a, **k))
    at = AppTest.from_file(APP, default_timeout=60)
    at.query_params["pause"] = "0"
    at.run()
    at.switch_page("views/experiment.py").run()
    at.switch_page("views/identification.py").run()
    at.button(key="run").click().run()
    assert not at.exception and at.session_state["_ident_result"].result.success
    assert len(kept) >= 3  # the Experiment page's data CSV, the run's data CSV and report
    s = Settings()
    prepared = compute.prepare(s.experiment, s.factors)
    alive = [weakref.ref(prepared), weakref.ref(prepared.data), weakref.ref(prepared.beta)]
    del prepared
    compute._prepare_small.clear()
    compute._prepare_large.clear()
    gc.collect()
    assert [ref() is None for ref in alive] == [True, True, True]  # nor its data, nor β
    assert kept[0]().startswith("t,r1,r2,u,y,alpha,beta")  # prepared again on the click
