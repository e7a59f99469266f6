"""A run as a session keeps it: one typed record for a live run, a finished run and step mode.

The Identification and Your-data pages keep their latest run in session state, the live run
under ``<store>_live`` while it goes, step mode under ``<store>_steps``, and a finished run
may be kept on the server for a shared link (:mod:`hansen_app.kept`). All of them are a
:class:`StoredRun`; the pages read its fields, never a dictionary's keys.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from typing import Any, Mapping, Sequence

from hansen_core import IdentificationResult, IterationRecord, RunState

__all__ = ["StoredRun"]


@dataclass(frozen=True)
class StoredRun:
    """One identification run of a page.

    Attributes
    ----------
    names : tuple of str
        The model's parameter names, in θ's order.
    fixed : tuple of str
        The parameters held at θ[0].
    truth : dict
        The plant's true θ (empty for uploaded data).
    ident_key : str
        The identification settings the run was made with (:func:`hansen_app.settings.spec_key`).
    context : dict
        What else must match for the result to describe the current data, e.g. the
        experiment's key (``{"exp_key": ...}``) or the upload's digest.
    records : sequence of IterationRecord
        The iterations so far (all of them once the run ended). While a run is live this is
        the list its callback appends to, so that a run cut short leaves what it did.
    result : IdentificationResult or None
        None while the run is live or step mode goes on.
    note, nfev, state :
        Step mode only: what the last step did, the predictor runs so far, and the
        :class:`hansen_core.RunState` to resume from.
    starts, finished :
        A live multi-start: the number of starts, and the list each finished start is
        appended to (:func:`hansen_core.multistart.stopped_starts` makes a result of it
        when the run is cut short).
    settings : dict
        The settings the run was computed with, as its JSON export states them (the
        experiment or the uploaded file, the factors, the identification options) — not
        the page's settings of the moment, which may have changed since.
    """

    names: tuple[str, ...]
    fixed: tuple[str, ...]
    truth: dict[str, float]
    ident_key: str
    context: dict[str, Any] = field(default_factory=dict)
    records: Sequence[IterationRecord] = ()
    result: IdentificationResult | None = None
    note: str = ""
    nfev: int = 0
    state: RunState | None = None
    starts: int = 1
    finished: list = field(default_factory=list)
    settings: dict[str, Any] = field(default_factory=dict)

    def matches(self, current: Mapping[str, Any], ident_key: str | None = None) -> bool:
        """Whether the run was made on the data ``current`` describes (every key agrees)
        and, when ``ident_key`` is given, with those identification settings."""
        same = all(self.context.get(k) == v for k, v in current.items())
        return same and (ident_key is None or self.ident_key == ident_key)

    def with_records(self, records, **changes: Any) -> "StoredRun":
        """The same run with these iterations (and other fields changed)."""
        return replace(self, records=tuple(records), **changes)

    def ended(self, result: IdentificationResult, records: Sequence[IterationRecord] | None = None
              ) -> "StoredRun":
        """The finished run: its result, and its iterations (default: those it has)."""
        return replace(self, result=result, records=tuple(self.records if records is None else records))
