"""Click options generated from a stage's parameter dataclass (:mod:`headmon.params`).

How a stage adopts it (``headmon laps`` does):

1. In the library, declare each user-settable field of the stage's parameter dataclass with
   :func:`headmon.params.param` (default, help, unit, range or choices, option name) and call
   :func:`headmon.params.check` from its ``__post_init__``.
2. In the command, decorate the click function with ``@param_options(StageParams)`` and take
   one argument ``params``: the dataclass built from the options given, every other field at
   its default. Pass it to the library's file wrapper unchanged.
3. Add a test that the command with no options writes what the library's file wrapper
   writes with default parameters (``tests/laps/test_files.py`` has one).

Numbers get the project's NaN/inf-refusing :class:`headmon.cli.common.FloatRange` (or an
``IntRange``) with the field's range, strings with choices a ``click.Choice``, booleans a flag
(``--x/--no-x`` when the default is true); the help shows the unit and the default.
"""
from __future__ import annotations

import dataclasses
import functools

import click

from headmon.cli.common import FloatRange
from headmon.params import nested_fields, option_name, user_fields


def _walk(cls, prefix=()):
    """(path of field names, field) of every :func:`param` field, nested dataclasses included."""
    for f in user_fields(cls):
        yield prefix + (f.name,), f
    for f in nested_fields(cls):
        yield from _walk(type(f.default), prefix + (f.name,))


def _key(path) -> str:
    return "_param__" + "__".join(path)


def _click_type(f):
    md = f.metadata
    r = md["range"]
    lo = r.get("above", r.get("at_least"))
    bounds = dict(min=lo, max=r.get("at_most"), min_open="above" in r)
    if md["choices"] is not None:
        return click.Choice(md["choices"])
    if isinstance(f.default, bool):
        return None
    if isinstance(f.default, int):
        return click.IntRange(**bounds)
    return FloatRange(**bounds)


def _option(path, f):
    md = f.metadata
    name = option_name(f)
    help_text = md["help"] + (f" Unit: {md['unit']}." if md["unit"] else "")
    if isinstance(f.default, bool):
        decl = [name] if not f.default else [f"{name}/--no-{name[2:]}"]
        return click.option(*decl, _key(path), is_flag=True, default=f.default, help=help_text,
                            show_default=f.default)
    return click.option(name, _key(path), type=_click_type(f), default=f.default, show_default=True, help=help_text)


def build(base, values: dict, prefix=()):
    """``base`` (a parameter dataclass instance) with the values ``{path of field names:
    value}`` put in, nested parameter dataclasses included; other fields keep ``base``'s."""
    kw = {f.name: values[prefix + (f.name,)] for f in user_fields(base) if prefix + (f.name,) in values}
    for f in nested_fields(base):
        kw[f.name] = build(getattr(base, f.name), values, prefix + (f.name,))
    return dataclasses.replace(base, **kw)


def param_options(cls):
    """Decorator: one click option per :func:`headmon.params.param` field of ``cls`` (nested
    ones too); the command function receives ``params=cls(...)`` instead of them."""
    fields = list(_walk(cls))

    def decorate(fn):
        @functools.wraps(fn)
        def run(*args, **kwargs):
            values = {path: kwargs.pop(_key(path)) for path, _ in fields}
            return fn(*args, params=build(cls(), values), **kwargs)

        for path, f in reversed(fields):
            run = _option(path, f)(run)
        return run
    return decorate
