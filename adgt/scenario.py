"""Scenario I/O: read and write YAML models (schema v1, see ``docs/models.md``).

Only ``yaml.safe_load`` semantics are used, YAML aliases are refused (they make
"billion laughs" documents possible and no model needs them), and every problem is reported
as a :class:`~adgt.errors.ModelError` naming the field.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import yaml

from .errors import ModelError
from .model import Model

__all__ = ["load_model", "loads_model", "parse_yaml", "dump_model", "dumps_model",
           "MAX_MODEL_BYTES"]

#: Largest model file accepted (bytes).
MAX_MODEL_BYTES = 20 * 1024 * 1024


class _Loader(yaml.SafeLoader):
    """SafeLoader that refuses aliases and caps nesting depth."""

    max_depth = 64

    def compose_node(self, parent, index):  # type: ignore[override]
        if self.check_event(yaml.AliasEvent):
            event = self.peek_event()
            raise ModelError(
                f"yaml: line {event.start_mark.line + 1}: aliases (*{event.anchor}) are not "
                "allowed in adgt models; write the value out"
            )
        self._depth = getattr(self, "_depth", 0) + 1
        if self._depth > self.max_depth:
            event = self.peek_event()
            raise ModelError(f"yaml: line {event.start_mark.line + 1}: document nested deeper "
                             f"than {self.max_depth} levels")
        try:
            return super().compose_node(parent, index)
        finally:
            self._depth -= 1

    def construct_mapping(self, node, deep=False):  # type: ignore[override]
        # PyYAML keeps the last of duplicate keys silently; a model with two `red:` or two
        # `ammo:` entries is almost certainly a mistake, so refuse it.
        if isinstance(node, yaml.MappingNode):
            seen: set = set()
            for key_node, _ in node.value:
                key = self.construct_object(key_node, deep=True)
                try:
                    dup = key in seen
                    seen.add(key)
                except TypeError:  # unhashable key: let PyYAML report it
                    break
                if dup:
                    raise ModelError(f"yaml: line {key_node.start_mark.line + 1}: duplicate key "
                                     f"{key!r} (each key may appear once in a mapping)")
        return super().construct_mapping(node, deep=deep)


def parse_yaml(text: str | bytes, *, source: str | None = None) -> Any:
    """The one YAML document of ``text``, read with the safe loader of models.

    Shared by models and study files: no aliases, no duplicate keys, bounded nesting, UTF-8.

    Raises
    ------
    ModelError
        One line naming the problem (not UTF-8, invalid YAML with its line and column, an
        alias, a duplicate key, too deep a nesting, or not exactly one document).
    """
    if isinstance(text, bytes):
        try:
            text = text.decode("utf-8")
        except UnicodeDecodeError as exc:
            raise ModelError(f"file: not UTF-8 text (byte {exc.start})", source=source) from None
    try:
        docs = list(yaml.load_all(text, Loader=_Loader))  # noqa: S506 - _Loader is a SafeLoader
    except ModelError as exc:  # an alias, a duplicate key, too deep a nesting
        raise ModelError(exc.problems, source=source) from None
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f"line {mark.line + 1}, column {mark.column + 1}: " if mark else ""
        problem = getattr(exc, "problem", None) or str(exc).splitlines()[0]
        raise ModelError(f"yaml: {where}{problem}", source=source) from None
    except RecursionError:
        raise ModelError("yaml: document nested too deeply", source=source) from None
    if len(docs) != 1:
        raise ModelError(f"yaml: expected exactly one YAML document, found {len(docs)}",
                         source=source)
    return docs[0]


def loads_model(text: str | bytes, *, source: str | None = None) -> Model:
    """Parse and validate a model from YAML text.

    Raises
    ------
    ModelError
        If the text is not a YAML mapping or the model is invalid.
    """
    return Model.from_dict(parse_yaml(text, source=source), source=source)


def load_model(path: str | os.PathLike[str]) -> Model:
    """Load and validate a YAML model file.

    Examples
    --------
    >>> import adgt
    >>> model = adgt.load_model("models/two-branches.yaml")  # doctest: +SKIP
    """
    p = Path(path)
    source = str(path)
    if not p.exists():
        raise ModelError("file: no such file", source=source)
    if p.is_dir():
        raise ModelError("file: is a directory, expected a YAML model file", source=source)
    size = p.stat().st_size
    if size > MAX_MODEL_BYTES:
        raise ModelError(f"file: {size} bytes is larger than the {MAX_MODEL_BYTES}-byte limit",
                         source=source)
    try:
        data = p.read_bytes()
    except OSError as exc:
        raise ModelError(f"file: cannot read ({exc.strerror})", source=source) from None
    return loads_model(data, source=source)


def dumps_model(model: Model) -> str:
    """Serialise a model to YAML text that :func:`loads_model` reads back to the same model."""
    return yaml.safe_dump(_flow_edges(model.to_dict()), sort_keys=False, default_flow_style=None,
                          width=100)


def dump_model(model: Model, path: str | os.PathLike[str]) -> None:
    """Write a model to a YAML file."""
    Path(path).write_text(dumps_model(model), encoding="utf-8")


def _flow_edges(spec: dict[str, Any]) -> dict[str, Any]:
    return {k: v for k, v in spec.items() if not (k == "description" and not v)}
