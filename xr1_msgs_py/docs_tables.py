"""Markdown tables of the stack's topics and parameters, generated from the code.

The README embeds them between `<!-- BEGIN generated:NAME -->` / `<!-- END generated:NAME -->`
markers; `python -m xr1_msgs_py.docs_tables --write README.md` refreshes them and a test
checks that the README matches the code. A field's description is the comment written
beside it, or the comment lines right above it, in the dataclass source.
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

# table name -> (module, dataclass, params file it describes)
PARAM_TABLES = {
    "node_params": ("xr1_policy_node.runtime.config", "NodeConfig", "config/node.yaml"),
    "sim_params": ("sim_bridge.config", "SimConfig", "config/sim.yaml"),
}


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


def param_table(module: str, cls_name: str) -> str:
    cls = getattr(importlib.import_module(module), cls_name)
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


def tables() -> dict[str, str]:
    out = {"topics": topic_table()}
    for name, (module, cls_name, _) in PARAM_TABLES.items():
        out[name] = param_table(module, cls_name)
    return out


def render(text: str, generated: dict[str, str]) -> str:
    """`text` with every generated block replaced by its current content."""
    for name, body in generated.items():
        pattern = re.compile(
            rf"(<!-- BEGIN generated:{name} -->\n).*?(<!-- END generated:{name} -->)", re.S)
        if not pattern.search(text):
            raise ValueError(f"no '<!-- BEGIN generated:{name} -->' block in the document")
        text = pattern.sub(lambda m, body=body: m.group(1) + body + "\n" + m.group(2), text)
    return text


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("document", type=Path, help="markdown file with generated blocks")
    parser.add_argument("--write", action="store_true", help="rewrite the blocks in place")
    args = parser.parse_args(argv)
    old = args.document.read_text()
    new = render(old, tables())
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
