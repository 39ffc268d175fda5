"""The package's imports run one way: each module imports only from its own layer or below, and
nothing imports in a circle. Type-only imports (under ``if TYPE_CHECKING:``) never run and are left out."""

import ast
import pathlib

import derl_rnn

PACKAGE = pathlib.Path(derl_rnn.__file__).parent
# bottom first; a module is in the layer of the longest name here that it is or is inside of
LAYERS = [
    ["derl_rnn.system"],
    ["derl_rnn.data", "derl_rnn.presets"],
    ["derl_rnn.cells", "derl_rnn.nets"],
    ["derl_rnn.config"],
    ["derl_rnn.envs", "derl_rnn.run_files"],
    ["derl_rnn.policy"],
    ["derl_rnn.algs", "derl_rnn.runner"],
    ["derl_rnn.trainer"],
    ["derl_rnn.trainers", "derl_rnn.analysis"],
    ["derl_rnn.cli", "derl_rnn.export", "derl_rnn.evaluate", "derl_rnn.studies"],
    ["derl_rnn.run", "derl_rnn.tune", "derl_rnn"],
]
# inside a layer's packages, the layers of their own
INNER = {
    "derl_rnn.envs": [
        ["derl_rnn.envs.ids", "derl_rnn.envs.user_wrappers", "derl_rnn.envs.spec", "derl_rnn.envs.wrappers"],
        ["derl_rnn.envs.make", "derl_rnn.envs.normalizers"],
        ["derl_rnn.envs.backends.base"],
        ["derl_rnn.envs.backends"],
        ["derl_rnn.envs.vec_env"],
        ["derl_rnn.envs.pipeline", "derl_rnn.envs"],
    ],
}


def module_name(path: pathlib.Path) -> str:
    parts = path.relative_to(PACKAGE.parent).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def runtime_imports(path: pathlib.Path) -> set[str]:
    """The derl_rnn modules a module imports when it runs (at its top or inside a function)."""
    tree = ast.parse(path.read_text())
    type_only = {
        id(node)
        for stmt in ast.walk(tree)
        if isinstance(stmt, ast.If) and "TYPE_CHECKING" in ast.unparse(stmt.test)
        for node in ast.walk(stmt)
    }
    found = set()
    for node in ast.walk(tree):
        if id(node) in type_only:
            continue
        if isinstance(node, ast.Import):
            found |= {a.name for a in node.names}
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            modules = [f"{node.module}.{a.name}" for a in node.names]
            found |= {m if (PACKAGE.parent / (m.replace(".", "/") + ".py")).exists() else node.module for m in modules}
    return {m for m in found if m.split(".")[0] == "derl_rnn"}


def rank(module: str, layers: list[list[str]]) -> tuple[int, int]:
    """(layer, length of the matching name): the longest name wins."""
    matches = [
        (len(name), i)
        for i, names in enumerate(layers)
        for name in names
        if module == name or module.startswith(name + ".")
    ]
    assert matches, f"{module} is in no layer of tests/test_layers.py: add it"
    length, layer = max(matches)
    return layer, length


def check_order(graph: dict[str, set[str]], layers: list[list[str]], within: str = "") -> list[str]:
    wrong = []
    for module, imports in graph.items():
        if not module.startswith(within):
            continue
        for imported in imports:
            if not imported.startswith(within):
                continue
            if rank(imported, layers)[0] > rank(module, layers)[0]:
                wrong.append(f"{module} imports {imported}, a layer above it")
    return wrong


def graph() -> dict[str, set[str]]:
    return {module_name(p): runtime_imports(p) for p in PACKAGE.rglob("*.py")}


def test_every_import_runs_down_the_layers():
    g = graph()
    wrong = check_order(g, LAYERS)
    for package, layers in INNER.items():
        inner = {m: {i for i in imports if i.startswith(package)} for m, imports in g.items() if m.startswith(package)}
        wrong += check_order(inner, layers, within=package)
    assert not wrong, "\n".join(sorted(wrong))


def test_no_module_imports_itself_round_a_circle():
    g = graph()

    def reach(start: str) -> set[str]:
        seen, todo = set(), list(g.get(start, ()))
        while todo:
            m = todo.pop()
            if m not in seen:
                seen.add(m)
                todo += g.get(m, ())
        return seen

    # a package's __init__ is imported with each of its modules, so only modules count as a circle's steps
    circles = [m for m in g if m in reach(m) and not (PACKAGE.parent / m.replace(".", "/") / "__init__.py").exists()]
    assert not circles, circles


def test_the_layers_test_would_catch_an_import_back_up():
    g = {"derl_rnn.config": {"derl_rnn.envs.user_wrappers"}}
    assert check_order(g, LAYERS) == ["derl_rnn.config imports derl_rnn.envs.user_wrappers, a layer above it"]
