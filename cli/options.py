"""Command-line options made from the settings dataclasses, so that ``--help`` and the defaults
are the dataclass's own: each field's one-line docstring becomes the option's help, its default
is shown from the field, and nothing is typed twice."""

from __future__ import annotations

import argparse
import ast
import dataclasses
import functools
import inspect
import itertools
import textwrap
from typing import Any


@functools.cache
def field_docs(cls: type) -> dict[str, str]:
    """The docstring written under each field of dataclass ``cls``, on one line (markup kept)."""
    tree = ast.parse(textwrap.dedent(inspect.getsource(cls)))
    (definition,) = [node for node in tree.body if isinstance(node, ast.ClassDef)]
    docs: dict[str, str] = {}
    body = definition.body
    for statement, following in itertools.pairwise(body):
        if (
            isinstance(statement, ast.AnnAssign)
            and isinstance(statement.target, ast.Name)
            and isinstance(following, ast.Expr)
            and isinstance(following.value, ast.Constant)
            and isinstance(following.value.value, str)
        ):
            docs[statement.target.id] = " ".join(following.value.value.split())
    return docs


def field_default(cls: type, name: str) -> Any:
    """The default value of field ``name`` of dataclass ``cls``."""
    (field,) = [f for f in dataclasses.fields(cls) if f.name == name]
    if field.default_factory is not dataclasses.MISSING:
        return field.default_factory()
    return field.default


def field_help(cls: type, name: str, default: Any = None) -> str:
    """``--help`` text of field ``name``: its docstring and its default (``default`` overrides
    the shown value, e.g. a preset's name for a nested settings object)."""
    doc = field_docs(cls)[name].replace("``", "").rstrip(".").replace("%", "%%")
    shown = field_default(cls, name) if default is None else default
    if isinstance(shown, bool):
        return doc
    return f"{doc} (default {shown})"


def option_name(name: str) -> str:
    """``il_episodes`` -> ``--il-episodes``."""
    return "--" + name.replace("_", "-")


def add_field_option(
    parser: argparse.ArgumentParser, cls: type, name: str, **kwargs: Any
) -> argparse.Action:
    """Add ``--<field>`` for field ``name`` of ``cls``: its type from the default (an int or
    float field), a flag for a bool field, help from the field; its default is None, so that an
    option not given keeps the stored setting. ``kwargs`` (``choices``, ``help``, ...) win."""
    default = field_default(cls, name)
    options: dict[str, Any] = {"default": None, "help": field_help(cls, name)}
    if isinstance(default, bool):
        options.update(action="store_const", const=True)
    elif isinstance(default, int | float) and "choices" not in kwargs:
        options["type"] = type(default)
    options.update(kwargs)
    return parser.add_argument(option_name(name), **options)


class _RenamedOption(argparse.Action):
    """An old option name that still works: it warns once, in one line, and stores into the
    new option's destination."""

    def __init__(self, option_strings: list[str], dest: str, new: str, **kwargs: Any) -> None:
        self.new = new
        super().__init__(option_strings, dest, **kwargs)

    def __call__(
        self,
        parser: argparse.ArgumentParser,
        namespace: argparse.Namespace,
        values: Any,
        option_string: str | None = None,
    ) -> None:
        import warnings

        warnings.warn(
            f"{option_string} is renamed {self.new} (same values); {option_string} goes in a "
            "later release",
            FutureWarning,
            stacklevel=2,
        )
        setattr(namespace, self.dest, values)


def add_renamed_option(
    parser: argparse.ArgumentParser, old: str, new_action: argparse.Action
) -> argparse.Action:
    """``old``, the name before a rename, as a hidden alias of ``new_action``'s option (same
    choices and type): it works and warns (:class:`FutureWarning`, one line on the CLI)."""
    return parser.add_argument(
        old,
        dest=new_action.dest,
        action=_RenamedOption,
        new=new_action.option_strings[0],
        choices=new_action.choices,
        type=new_action.type,
        default=argparse.SUPPRESS,
        help=argparse.SUPPRESS,
    )
