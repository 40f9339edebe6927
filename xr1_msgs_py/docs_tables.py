"""Markdown tables of the stack's topics and parameters, generated from the code.

The README embeds them between `<!-- BEGIN generated:NAME ... -->` / `<!-- END generated:NAME -->`
markers; `python -m xr1_msgs_py.docs_tables --write README.md` refreshes them and a test
checks that the README matches the code. A field's description is the comment written
beside it, or the comment lines right above it, in the dataclass source.

A block names what it shows: `<!-- BEGIN generated:topics -->` the stack's topics,
`<!-- BEGIN generated:NAME MODULE:CLASS -->` the fields of a params dataclass. The document
names the class (as `python -m pydoc NAME` is told one), so the message layer names nothing of
the packages above it.
"""

from __future__ import annotations

import argparse
import dataclasses
import importlib
import inspect
import io
import re
import sys
import tokenize
from pathlib import Path

# A generated block: its name, the MODULE:CLASS of a params table (none for `topics`), its body.
BLOCK = re.compile(r"(<!-- BEGIN generated:(\w+)(?: ([\w.]+):(\w+))? -->\n).*?"
                   r"(<!-- END generated:\2 -->)", re.S)


def field_comments(cls: type) -> dict[str, str]:
    """Comment text per field of a dataclass, read from its source."""
    source = inspect.getsource(cls)
    names = {f.name for f in dataclasses.fields(cls)}
    comments: dict[str, str] = {}
    pending: list[str] = []
    line_field: dict[int, str] = {}
    lines = source.splitlines()
    for number, line in enumerate(lines, start=1):
        match = re.match(r"\s+(\w+)\s*:", line)
        if match and match.group(1) in names:
            line_field[number] = match.group(1)
    for tok in tokenize.generate_tokens(io.StringIO(source).readline):
        row = tok.start[0]
        if tok.type == tokenize.COMMENT:
            text = tok.string.lstrip("#").strip()
            if row in line_field:  # trailing comment on the field's own line
                name = line_field[row]
                comments[name] = " ".join(filter(None, [comments.get(name, ""), text]))
            elif not text.startswith("---"):  # section rulers are not descriptions
                pending.append(text)
        elif tok.type == tokenize.NAME and row in line_field and tok.string == line_field[row]:
            if pending:
                comments[tok.string] = " ".join(pending)
            pending = []
        elif tok.type == tokenize.NL and tok.line.strip() == "":
            pending = []
    return comments


def _cell(value: object) -> str:
    return str(value).replace("|", "\\|")


def param_table(cls: type) -> str:
    comments = field_comments(cls)
    rows = ["| parameter | type | default | meaning |", "|---|---|---|---|"]
    hints = inspect.get_annotations(cls, eval_str=True)
    for f in dataclasses.fields(cls):
        tp = hints[f.name]
        default = repr(f.default) if f.default is not dataclasses.MISSING else "(required)"
        rows.append(f"| `{f.name}` | {getattr(tp, '__name__', str(tp))} | `{_cell(default)}` "
                    f"| {_cell(comments.get(f.name, ''))} |")
    return "\n".join(rows)


def topic_table() -> str:
    from xr1_msgs_py import qos, topics

    def qos_name(profile) -> str:
        return f"{profile.reliability.name.lower().replace('_', ' ')}, depth {profile.depth}"

    rows = ["| topic | type | QoS |", "|---|---|---|"]
    for topic, type_name in topics.TYPES.items():
        rows.append(f"| `{topic}` | `{type_name}` | {qos_name(qos.QOS_BY_TOPIC[topic])} |")
    return "\n".join(rows)


def blocks(text: str) -> dict[str, str]:
    """Generated block name -> MODULE:CLASS it documents ("" for `topics`)."""
    return {m.group(2): f"{m.group(3)}:{m.group(4)}" if m.group(3) else ""
            for m in BLOCK.finditer(text)}


def render(text: str) -> str:
    """`text` with every generated block replaced by its current content."""
    def block(m: re.Match) -> str:
        name, module, cls_name = m.group(2), m.group(3), m.group(4)
        if module:
            body = param_table(getattr(importlib.import_module(module), cls_name))
        elif name == "topics":
            body = topic_table()
        else:
            raise ValueError(f"generated block {name!r} names no MODULE:CLASS to document")
        return m.group(1) + body + "\n" + m.group(5)

    if not BLOCK.search(text):
        raise ValueError("no '<!-- BEGIN generated:NAME -->' block in the document")
    return BLOCK.sub(block, text)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("document", type=Path, help="markdown file with generated blocks")
    parser.add_argument("--write", action="store_true", help="rewrite the blocks in place")
    args = parser.parse_args(argv)
    old = args.document.read_text()
    new = render(old)
    if args.write:
        args.document.write_text(new)
        return 0
    if new != old:
        print(f"{args.document}: generated tables are out of date; run "
              f"python -m xr1_msgs_py.docs_tables --write {args.document}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
