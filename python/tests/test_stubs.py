"""The type stubs match the compiled module: the same names, the same public members of each
class (methods and properties), and the same parameter names where the binary exposes its
signatures."""

import ast
import inspect
from pathlib import Path

import mote
from mote import _mote

STUB = Path(mote.__file__).with_name("_mote.pyi")


def stub_tree():
    tree = ast.parse(STUB.read_text())
    names, classes, functions = set(), {}, {}
    for node in tree.body:
        if isinstance(node, ast.ClassDef):
            members = {}
            for item in node.body:
                if isinstance(item, ast.FunctionDef):
                    members[item.name] = [a.arg for a in item.args.args + item.args.kwonlyargs]
            classes[node.name] = members
            names.add(node.name)
        elif isinstance(node, ast.FunctionDef):
            functions[node.name] = [a.arg for a in node.args.args + node.args.kwonlyargs]
            names.add(node.name)
        elif isinstance(node, ast.AnnAssign) and isinstance(node.target, ast.Name):
            names.add(node.target.id)
    return names, classes, functions


def public(cls):
    return {n for n in vars(cls) if not n.startswith("_")} | ({"__len__"} & set(vars(cls)))


def test_every_name_in_the_module_is_in_the_stub_and_back():
    names, classes, functions = stub_tree()
    module = {n for n in vars(_mote) if not (n.startswith("__") and n != "__version__")}
    assert module == names & module, f"missing from the stub: {module - names}"
    declared = set(classes) | set(functions) | {"__version__"}
    assert declared <= module, f"in the stub only: {declared - module}"


def test_class_members_and_parameters_match():
    _, classes, functions = stub_tree()
    for name, members in classes.items():
        cls = getattr(_mote, name)
        stub_members = {m for m in members if not m.startswith("_")} | ({"__len__"} & set(members))
        assert public(cls) == stub_members, f"{name}: binary {sorted(public(cls))}, stub {sorted(stub_members)}"
        for member, params in members.items():
            target = cls if member == "__init__" else getattr(cls, member, None)
            try:
                signature = inspect.signature(target)
            except (TypeError, ValueError):
                continue  # properties and methods without a text signature
            binary = [p for p in signature.parameters if p not in ("self", "cls", "args", "kwargs")]
            stub = [p for p in params if p not in ("self", "cls")]
            if isinstance(target, type) or member == "__init__":
                assert binary == stub, f"{name}(): binary {binary}, stub {stub}"
            elif not isinstance(inspect.getattr_static(cls, member), property):
                assert binary == stub, f"{name}.{member}: binary {binary}, stub {stub}"
    for name, params in functions.items():
        binary = list(inspect.signature(getattr(_mote, name)).parameters)
        assert binary == params, f"{name}: binary {binary}, stub {params}"
