"""Puts the native module's docstrings (the Rust doc comments) into `fgrcl/_native.pyi`, so
that editors show them; `--check` fails instead when the stubs' docstrings differ from the
installed module's.

    python tools/stub_docs.py [--check] [path/to/_native.pyi]
"""

import ast
import inspect
import pathlib
import sys

import fgrcl._native as native

STUB = pathlib.Path(__file__).resolve().parents[1] / "fgrcl" / "_native.pyi"


def doc_lines(doc, indent):
    doc = inspect.cleandoc(doc or "").replace('"""', "'''")
    if not doc:
        return []
    lines = doc.split("\n")
    if len(lines) == 1:
        return [f'{indent}"""{lines[0]}"""']
    return [f'{indent}"""{lines[0]}'] + [f"{indent}{l}" if l else "" for l in lines[1:]] + [f'{indent}"""']


def runtime(path):
    """The docstring of `native.<path>`, or None for dunders and inherited documentation."""
    if path[-1].startswith("__"):
        return None
    obj = native
    for name in path:
        obj = getattr(obj, name, None)
        if obj is None:
            return None
    doc = getattr(obj, "__doc__", None)
    if doc in (object.__doc__, type.__doc__, Exception.__doc__):
        return None
    return doc


def strip_docstrings(text):
    """The stub with every docstring removed and every body `...`."""
    tree = ast.parse(text)
    lines = text.split("\n")
    drop, fix = set(), []
    for node in ast.walk(tree):
        if isinstance(node, (ast.ClassDef, ast.FunctionDef)):
            body = node.body
            if body and isinstance(body[0], ast.Expr) and isinstance(body[0].value, ast.Constant) \
                    and isinstance(body[0].value.value, str):
                drop.update(range(body[0].lineno - 1, body[0].end_lineno))
                if len(body) == 1:
                    fix.append(body[0].lineno - 2)
    for i in fix:
        lines[i] = lines[i].rstrip() + " ..."
    return "\n".join(l for i, l in enumerate(lines) if i not in drop)


def with_docstrings(text):
    text = strip_docstrings(text)
    tree = ast.parse(text)
    lines = text.split("\n")
    inserts = []  # (line index after which to insert, new lines, line to shorten or None)

    def visit(nodes, path, indent):
        for node in nodes:
            if isinstance(node, ast.ClassDef):
                doc = runtime(path + [node.name])
                head = node.body[0].lineno - 1 if node.body[0].lineno > node.lineno else None
                inserts.append((node.lineno - 1, doc_lines(doc, indent + "    "), node.lineno - 1 if head is None else None))
                visit(node.body, path + [node.name], indent + "    ")
            elif isinstance(node, ast.FunctionDef):
                doc = runtime(path + [node.name])
                inserts.append((node.end_lineno - 1, doc_lines(doc, indent + "    "), node.end_lineno - 1))

    visit(tree.body, [], "")
    for after, new, shorten in sorted(inserts, key=lambda t: -t[0]):
        if not new:
            continue
        if shorten is not None and lines[shorten].rstrip().endswith("..."):
            lines[shorten] = lines[shorten].rstrip()[:-3].rstrip()
        lines[after + 1:after + 1] = new
    return "\n".join(lines)


def main():
    args = [a for a in sys.argv[1:] if a != "--check"]
    path = pathlib.Path(args[0]) if args else STUB
    text = path.read_text()
    new = with_docstrings(text)
    if "--check" in sys.argv:
        if new != text:
            sys.exit(f"{path}: docstrings differ from the installed module's; run python/tools/stub_docs.py")
        print(f"{path}: docstrings as in the module")
        return
    path.write_text(new)
    print(f"{path}: docstrings written")


if __name__ == "__main__":
    main()
