"""What a cached result depends on in the package's own code: code hashes and import closures.

Two caches key on code, so that an edit of the code that computes a result invalidates it and
no key carries a hand-bumped version:

- the result cache (:func:`gensss.experiments.cache.code_version`): every computing module;
- the synthetic materials (:func:`gensss.synth.recipes.synth_code`): the modules the material
  builder imports, directly or through others (:func:`import_closure`), so an edit of the
  physics rebuilds the materials and an edit of the renderer or a baseline does not.

A module's code is its syntax tree without docstrings (:func:`code_of`): comments, docstrings
and layout are not in a key. Parsing is remembered per file's bytes in a JSON memo
(:func:`code_hashes`), so a new process parses only the modules that changed.
"""

from __future__ import annotations

import ast
import hashlib
import json
import sys
from pathlib import Path

from ._io import atomic_write

__all__ = ["code_of", "code_hashes", "files_hash", "import_closure", "CODE_MEMO"]

#: File name of the memo of code hashes, in a cache's base folder: parsing and dumping the
#: syntax trees of the whole package took 1.1 s, once in every chapter's kernel.
CODE_MEMO = "code-hashes.json"
_MEMO_SIZE = 4096  # entries kept (each edit of a module adds one)
_SEEN: dict[str, str] = {}  # this process's hashes (a memo elsewhere may lack them)


def code_of(path: Path) -> bytes:
    """What of a module can change a result: its syntax tree without docstrings
    (``ast.dump``, no line numbers), so that comments, docstrings and layout are not in
    the key; a file that does not parse counts as its bytes."""
    src = path.read_bytes()
    try:
        tree = ast.parse(src)
    except SyntaxError:
        return src
    scopes = (ast.Module, ast.ClassDef, ast.FunctionDef, ast.AsyncFunctionDef)
    for node in ast.walk(tree):
        first = node.body[0] if isinstance(node, scopes) and node.body else None
        if isinstance(first, ast.Expr) and isinstance(first.value, ast.Constant) \
                and isinstance(first.value.value, str):
            node.body[0] = ast.Pass()
    return ast.dump(tree).encode()


def code_hashes(files: list[Path], memo_path: Path, write: bool = True) -> list[str]:
    """SHA-256 of :func:`code_of` per file, through the memo at ``memo_path`` (keyed by the
    bytes' SHA-256 and the Python version, which prints the trees; a memo that cannot be
    read is rebuilt, one that cannot be written is skipped; ``write=False`` never writes)."""
    try:
        memo = json.loads(memo_path.read_text())
        memo = memo if isinstance(memo, dict) else {}
    except (OSError, ValueError):
        memo = {}
    py = "py%d.%d|" % sys.version_info[:2]
    out, new = [], {}
    for p in files:
        raw = hashlib.sha256(py.encode() + p.read_bytes()).hexdigest()
        code = memo.get(raw)
        if not isinstance(code, str):
            code = new[raw] = _SEEN.get(raw) or hashlib.sha256(code_of(p)).hexdigest()
        out.append(_SEEN.setdefault(raw, code))
    if new and write:
        memo.update(new)
        try:
            memo_path.parent.mkdir(parents=True, exist_ok=True)
            atomic_write(memo_path, json.dumps(dict(list(memo.items())[-_MEMO_SIZE:])).encode())
        except OSError:  # a read-only cache: the hashes are recomputed next time
            pass
    return out


def files_hash(files: list[Path], root: Path, memo_path: Path, write: bool = True) -> str:
    """SHA-256 (16 hex digits) of the files' paths relative to ``root`` and their code."""
    h = hashlib.sha256()
    for p, code in zip(files, code_hashes(files, memo_path, write), strict=True):
        h.update(p.relative_to(root).as_posix().encode())
        h.update(b"\0")
        h.update(code.encode())
    return h.hexdigest()[:16]


def _module_file(root: Path, parts: list[str]) -> Path | None:
    p = root.joinpath(*parts)
    if (p / "__init__.py").is_file():
        return p / "__init__.py"
    return p.with_suffix(".py") if parts and p.with_suffix(".py").is_file() else None


_IMPORTS: dict[tuple[str, str, str], list[str]] = {}  # (bytes' SHA-256, root, file): imports


def _imports(path: Path, root: Path) -> set[Path]:
    """The package's modules that ``path`` imports, anywhere in its body (a function's own
    imports too): ``import pkg.a``, ``from .a import b`` (``a``, and ``a.b`` if that is a
    module), ``from .. import c`` (the package's ``__init__`` and ``c`` if it is a module).
    The package's name is ``root.name``; imports of other packages are not followed.
    Remembered per file's bytes in this process (parsing the builder's 21 modules took
    0.12 s, once per material load)."""
    src = path.read_bytes()
    key = (hashlib.sha256(src).hexdigest(), str(root), path.relative_to(root).as_posix())
    if key not in _IMPORTS:
        found = _parse_imports(src, path, root)
        _IMPORTS[key] = sorted(f.relative_to(root).as_posix() for f in found)
    return {root / r for r in _IMPORTS[key]}


def _parse_imports(src: bytes, path: Path, root: Path) -> set[Path]:
    rel = path.relative_to(root).with_suffix("").parts
    package = list(rel[:-1])  # a module's package; an __init__'s is its own folder
    out: set[Path] = set()
    for node in ast.walk(ast.parse(src)):
        bases: list[list[str]] = []
        names: list[str] = []
        if isinstance(node, ast.Import):
            bases = [a.name.split(".")[1:] for a in node.names
                     if a.name.split(".")[0] == root.name]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                if node.level - 1 > len(package):
                    continue  # beyond the package: not ours
                up = package[:len(package) - (node.level - 1)]
                bases = [up + (node.module.split(".") if node.module else [])]
            elif node.module and node.module.split(".")[0] == root.name:
                bases = [node.module.split(".")[1:]]
            names = [a.name for a in node.names]
        for base in bases:
            for parts in [base] + [base + [n] for n in names]:
                f = _module_file(root, parts)
                if f is not None:
                    out.add(f)
    return out


def import_closure(starts: list[Path], root: Path) -> list[Path]:
    """Every module of the package under ``root`` that the ``starts`` import, directly or
    through others (:func:`_imports`), with the packages' ``__init__`` files that importing
    them runs; sorted by relative path. Conservative: a module imported only inside a
    function that never runs counts, and so does everything an ``__init__`` imports."""
    seen: set[Path] = set()
    todo = list(starts)
    while todo:
        p = todo.pop()
        if p in seen:
            continue
        seen.add(p)
        todo += _imports(p, root)
        parts = list(p.relative_to(root).parts[:-1])
        todo += [f for i in range(len(parts) + 1)
                 if (f := _module_file(root, parts[:i])) is not None]
    return sorted(seen, key=lambda q: q.relative_to(root).as_posix())
