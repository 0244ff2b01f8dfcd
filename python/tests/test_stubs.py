"""The type stubs describe the module exactly: every public name of ``kraken._kraken`` is
in ``_kraken.pyi`` and vice versa, class by class, and ``kraken`` re-exports them all."""

from __future__ import annotations

import ast
import inspect
from pathlib import Path

import kraken
import kraken._kraken as ext

STUB = Path(kraken.__file__).with_name("_kraken.pyi")


def stub_names() -> tuple[set[str], dict[str, set[str]]]:
    tree = ast.parse(STUB.read_text())
    top: set[str] = set()
    members: dict[str, set[str]] = {}
    for node in tree.body:
        if isinstance(node, ast.ClassDef):
            top.add(node.name)
            members[node.name] = {
                n.name for n in node.body if isinstance(n, ast.FunctionDef) and not n.name.startswith("_")
            }
        elif isinstance(node, ast.FunctionDef):
            top.add(node.name)
        elif isinstance(node, ast.AnnAssign) and isinstance(node.target, ast.Name):
            # A module constant (type aliases and dunders are not runtime names here).
            alias = isinstance(node.annotation, ast.Name) and node.annotation.id == "TypeAlias"
            if not alias and not node.target.id.startswith("_"):
                top.add(node.target.id)
    return top, members


def test_stub_and_module_have_the_same_names() -> None:
    top, members = stub_names()
    public = {n for n in dir(ext) if not n.startswith("_")}
    assert top == public
    assert set(kraken.__all__) == public
    for cls, names in members.items():
        runtime = getattr(ext, cls)
        base = ValueError if issubclass(runtime, BaseException) else object
        own = {n for n in dir(runtime) if not n.startswith("_") and not hasattr(base, n)}
        assert names == own, cls


def test_py_typed_and_docstrings() -> None:
    assert STUB.with_name("py.typed").exists()
    assert kraken.__doc__
    for name in kraken.__all__:
        obj = getattr(kraken, name)
        assert inspect.getdoc(obj), name
        if inspect.isclass(obj):
            for member, value in vars(obj).items():
                if not member.startswith("_"):
                    assert inspect.getdoc(value), f"{name}.{member}"


def stub_params(fn: ast.FunctionDef) -> list[tuple[str, str]]:
    a = fn.args
    pos = [(x.arg, "positional") for x in a.posonlyargs + a.args if x.arg != "self"]
    return pos + [(x.arg, "keyword") for x in a.kwonlyargs]


def runtime_params(obj) -> list[tuple[str, str]]:
    out = []
    for p in inspect.signature(obj).parameters.values():
        if p.name == "self":
            continue
        kind = "keyword" if p.kind is inspect.Parameter.KEYWORD_ONLY else "positional"
        out.append((p.name, kind))
    return out


def test_stub_signatures_match_the_module() -> None:
    """Parameter names and kinds (positional or keyword-only) of every function, method and
    constructor in the stubs are those of the compiled module."""
    checked = 0
    for node in ast.parse(STUB.read_text()).body:
        if isinstance(node, ast.FunctionDef):
            assert stub_params(node) == runtime_params(getattr(ext, node.name)), node.name
            checked += 1
        elif isinstance(node, ast.ClassDef):
            runtime = getattr(ext, node.name)
            for fn in node.body:
                if not isinstance(fn, ast.FunctionDef):
                    continue
                if any(isinstance(d, ast.Name) and d.id == "property" for d in fn.decorator_list):
                    continue
                target = runtime if fn.name == "__init__" else getattr(runtime, fn.name)
                assert stub_params(fn) == runtime_params(target), f"{node.name}.{fn.name}"
                checked += 1
    assert checked > 30


def test_version_is_the_workspace_version() -> None:
    import importlib.metadata
    import tomllib

    root = Path(__file__).resolve().parents[2] / "Cargo.toml"
    workspace = tomllib.loads(root.read_text())["workspace"]["package"]["version"]
    assert kraken.__version__ == workspace
    assert importlib.metadata.version("kraken") == workspace
