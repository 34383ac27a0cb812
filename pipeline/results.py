"""The base of the typed stage results that are a metadata record (fuse's ``fusion``, laps'
run summary, stats' ``headmon`` record, calibrate noise's noise.json): a frozen dataclass of
the record's figures as fields, plus ``record``, the record itself with every key."""
from __future__ import annotations

import dataclasses
from typing import Any, TypeVar

T = TypeVar("T", bound="RecordResult")


class RecordResult:
    """Mixin of such a result: :meth:`from_record` reads a stored record, :meth:`as_dict`
    gives it back (a new dict). A subclass is a dataclass with a ``record`` field last."""

    record: dict

    @classmethod
    def from_record(cls: type[T], record: dict) -> T:
        """The result of a record: each field its key's value (None where the record lacks it)."""
        names = [f.name for f in dataclasses.fields(cls) if f.name != "record"]  # type: ignore[arg-type]  # the mixin is not a dataclass; its subclasses are
        make: Any = cls
        return make(**cls._missing({k: record.get(k) for k in names}), record=dict(record))

    @classmethod
    def _missing(cls, values: dict) -> dict:
        """The field values with what an older or partial record lacks filled in (default: as is)."""
        return values

    def as_dict(self) -> dict:
        """The record, every key (a new dict)."""
        return dict(self.record)
