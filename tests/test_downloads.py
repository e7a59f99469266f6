"""Tests of hansen_app.downloads: the data CSV built on click (issue 15, item 3)."""

from __future__ import annotations

import numpy as np

from hansen_app import downloads
from hansen_core import ExperimentSettings, simulate, write_data_csv


def test_the_data_csv_is_written_only_when_called_and_equals_the_export(monkeypatch):
    data = simulate(ExperimentSettings(n=50, sigma2=1e-4))
    alpha, beta = np.arange(50.0), -np.arange(50.0)
    calls = []
    monkeypatch.setattr(downloads, "write_data_csv", lambda *a: calls.append(a) or write_data_csv(*a))
    build = downloads.data_csv(data, alpha, beta)
    assert calls == []
    text = build()
    assert len(calls) == 1
    assert text == write_data_csv(data, alpha=alpha, beta=beta)
    assert text.splitlines()[0] == "t,r1,r2,u,y,alpha,beta"
    assert downloads.data_csv(data)().splitlines()[0] == "t,r1,r2,u,y"
