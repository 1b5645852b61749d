"""Command-line flags generated from config dataclasses: one set of names, defaults and help texts.

Each field of a config dataclass becomes ``--field-name``; its help is the field's attribute
docstring (the string literal on the line after the field), its default the dataclass default, and
its choices, when given, come from a registry at parse time. Parsing never imports the code behind
the choices, so ``--help`` stays fast.

    @dataclass
    class Config:
        epochs: int = 20
        \"\"\"passes over the training split\"\"\"

    parser = argparse.ArgumentParser()
    add_flags(parser, Config)
    cfg = config_from_args(Config, parser.parse_args(["--epochs", "3"]))

Types understood: ``int``, ``float``, ``str``, ``bool`` (``--x`` / ``--no-x``), ``X | None`` of those,
and ``list[str] | None`` / ``tuple[str, ...]`` (comma-separated; ``all`` means None).
"""

from __future__ import annotations

import argparse
import ast
import dataclasses
import inspect
import textwrap
from collections.abc import Callable, Iterable, Sequence
from functools import cache
from typing import Any

ALL = "all"


@cache
def field_docs(cls: type) -> dict[str, str]:
    """{field name: its attribute docstring} of a dataclass (empty where it has none)."""
    try:
        tree = ast.parse(textwrap.dedent(inspect.getsource(cls)))
    except (OSError, TypeError):
        return {}
    body = tree.body[0].body if tree.body and isinstance(tree.body[0], ast.ClassDef) else []
    docs: dict[str, str] = {}
    for node, nxt in zip(body, body[1:], strict=False):
        if (isinstance(node, ast.AnnAssign) and isinstance(node.target, ast.Name)
                and isinstance(nxt, ast.Expr) and isinstance(nxt.value, ast.Constant)
                and isinstance(nxt.value.value, str)):
            docs[node.target.id] = " ".join(nxt.value.value.replace("``", "").split())
    return docs


class DefaultsFormatter(argparse.ArgumentDefaultsHelpFormatter):
    """Shows each optional flag's default once (not for required flags or help that names it)."""

    def _get_help_string(self, action: argparse.Action) -> str | None:
        text = action.help or ""
        if action.required or "(default:" in text or action.default in (None, argparse.SUPPRESS):
            return text
        if isinstance(action, argparse._StoreTrueAction | argparse._StoreFalseAction):
            return text
        return super()._get_help_string(action)


def flag_name(field: str) -> str:
    """``train_per_group`` -> ``--train-per-group``."""
    return "--" + field.replace("_", "-")


def split_list(text: str) -> list[str] | None:
    """``"a,b"`` -> ``["a", "b"]``; ``"all"`` -> None (every one)."""
    if text.strip() == ALL:
        return None
    items = [t.strip() for t in text.split(",") if t.strip()]
    if not items:
        raise argparse.ArgumentTypeError(f"expected a comma-separated list or {ALL!r}, got {text!r}")
    return items


class RegistryChoice:
    """An argparse ``type`` that accepts the names of a registry, read when the flag is parsed."""

    def __init__(self, kind: str, names: Callable[[], Iterable[str]]) -> None:
        self.kind, self.names = kind, names
        self.__name__ = kind  # argparse names the type in its error messages

    def __call__(self, text: str) -> str:
        names = sorted(self.names())
        if text not in names:
            raise argparse.ArgumentTypeError(
                f"unknown {self.kind} {text!r}; choose one of {', '.join(names)}")
        return text


def add_flags(
    parser: argparse.ArgumentParser,
    cls: type,
    *,
    skip: Sequence[str] = (),
    required: Sequence[str] = (),
    choices: dict[str, RegistryChoice] | None = None,
    defaults: dict[str, Any] | None = None,
    help: dict[str, str] | None = None,
) -> None:
    """Add one flag per field of dataclass ``cls`` (except ``skip``) to ``parser``."""
    docs, choices, defaults, help = field_docs(cls), choices or {}, defaults or {}, help or {}
    hints = _type_names(cls)
    for f in dataclasses.fields(cls):
        if f.name in skip or f.name == "extra":
            continue
        default = defaults.get(f.name, _default(f))
        text = help.get(f.name) or docs.get(f.name, "")
        kwargs = _kind(hints[f.name], f.name, choices.get(f.name))
        if f.name in choices:
            text = f"{text} [{'|'.join(sorted(choices[f.name].names()))}]".strip()
        if f.name in required:
            kwargs["required"] = True
        else:
            kwargs["default"] = default
            if kwargs.get("action") is not argparse.BooleanOptionalAction:  # that one adds its own
                shown = "None" if default is None and kwargs.get("type") is not split_list else _show(default)
                text = f"{text} (default: {shown})".strip()
        parser.add_argument(flag_name(f.name), dest=f.name, help=text, **kwargs)


def config_from_args(cls: type, args: argparse.Namespace, **overrides: Any) -> Any:
    """Build ``cls`` from the parsed flags that are its fields (plus ``overrides``)."""
    values = {f.name: getattr(args, f.name) for f in dataclasses.fields(cls) if hasattr(args, f.name)}
    values.update(overrides)
    return cls(**values)


def _default(f: dataclasses.Field) -> Any:
    if f.default is not dataclasses.MISSING:
        return f.default
    if f.default_factory is not dataclasses.MISSING:
        return f.default_factory()
    return None


def _show(value: Any) -> str:
    if isinstance(value, list | tuple):
        return ",".join(map(str, value))
    return ALL if value is None else str(value)


def _type_names(cls: type) -> dict[str, str]:
    return {f.name: (f.type if isinstance(f.type, str) else getattr(f.type, "__name__", str(f.type)))
            for f in dataclasses.fields(cls)}


def _kind(type_name: str, name: str, choice: RegistryChoice | None) -> dict[str, Any]:
    base = type_name.replace(" ", "").replace("|None", "").replace("None|", "")
    if base == "bool":
        return {"action": argparse.BooleanOptionalAction}
    if base in ("list[str]", "tuple[str,...]"):
        return {"type": split_list, "metavar": "A,B|all"}
    if choice is not None:
        return {"type": choice, "metavar": choice.kind.upper()}
    conv = {"int": int, "float": float, "str": str}.get(base)
    if conv is None:
        raise TypeError(f"no flag type for field {name!r} of type {type_name!r}")
    return {"type": conv}
