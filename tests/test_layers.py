"""The package's layering, read from the source with `ast`: no import cycles, lower layers never import
higher ones, no private names cross module boundaries, and the notebooks and benchmarks use only the
public API."""

import ast
import json
import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PACKAGE = ROOT / "rbf_tutorial"

LAYERS = [
    {  # building blocks: each knows nothing of agents or training
        "errors",
        "schedules",
        "variants",
        "config",
        "envs",
        "rbf",
        "networks",
        "losses",
        "targets",
        "replay",
        "sum_tree",
        "prioritized",
        "nstep",
        "checkpoint",
        "flops",
        "plotting",
        "render",
        "bandit",
        "stats",
    },
    {"presets"},  # config, variants and errors only
    {"agent"},
    {"run_dir"},
    {"diagnostics"},  # measurements of an agent during training, written as a CSV
    {"trainer"},
    {"rbfdqn"},
    {"sweep", "report"},  # runs of a grid and their tables: above training, below the command line
    {"cli"},
    {"__init__", "__main__"},
]
LAYER = {name: i for i, layer in enumerate(LAYERS) for name in layer}

# Private attributes of third-party objects the package reaches for (nothing public does the job).
THIRD_PARTY_PRIVATE = {
    ("agent", "torch._foreach_lerp_"),  # torch's fused in-place lerp over a list of tensors
    ("render", "renderer._get_viewer"),  # gymnasium's MujocoRenderer: no public handle on the scene
    # torch's CPU feature probes (the public get_cpu_capability() says AVX512, not its bf16 units)
    ("networks", "torch.cpu._is_avx512_bf16_supported"),
    ("networks", "torch.cpu._is_amx_tile_supported"),
}


def modules():
    return {
        path.stem: ast.parse(path.read_text(), filename=str(path)) for path in sorted(PACKAGE.glob("*.py"))
    }


def imports(name, tree, known):
    """(module imported, names taken from it, line) for every rbf_tutorial import in a module,
    those inside functions included."""
    found = []
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom):
            if node.level == 0:
                if node.module is None or not (
                    node.module == "rbf_tutorial" or node.module.startswith("rbf_tutorial.")
                ):
                    continue
                target = node.module.partition(".")[2]
            else:
                assert node.level == 1, f"{name}.py:{node.lineno} imports from above the package"
                target = node.module or ""
            if target:  # from .x import a, b
                found.append((target.partition(".")[0], [a.name for a in node.names], node.lineno))
            else:  # from . import x (a module) or from . import NAME (from __init__)
                for alias in node.names:
                    if alias.name in known:
                        found.append((alias.name, [], node.lineno))
                    else:
                        found.append(("__init__", [alias.name], node.lineno))
        elif isinstance(node, ast.Import):
            for alias in node.names:
                if alias.name == "rbf_tutorial":
                    found.append(("__init__", [], node.lineno))
                elif alias.name.startswith("rbf_tutorial."):
                    found.append((alias.name.split(".")[1], [], node.lineno))
    return found


def graph():
    trees = modules()
    known = set(trees)
    edges = {name: set() for name in trees}
    for name, tree in trees.items():
        for target, _, line in imports(name, tree, known):
            assert target in known, f"{name}.py:{line} imports rbf_tutorial.{target}, which does not exist"
            if target != name:
                edges[name].add(target)
    return edges


def test_every_module_has_a_layer():
    names = set(modules())
    assert names - set(LAYER) == set(), "new modules: add them to LAYERS"
    assert set(LAYER) - names == set(), "LAYERS names modules that no longer exist"


def test_the_module_graph_has_no_cycle():
    edges = graph()
    state, path = {}, []

    def visit(node):
        state[node] = "open"
        path.append(node)
        for nxt in sorted(edges[node]):
            if state.get(nxt) == "open":
                cycle = path[path.index(nxt) :] + [nxt]
                raise AssertionError("import cycle: " + " -> ".join(cycle))
            if nxt not in state:
                visit(nxt)
        path.pop()
        state[node] = "done"

    for node in sorted(edges):
        if node not in state:
            visit(node)


def test_no_module_imports_a_higher_layer():
    edges = graph()
    unplaced = sorted(set(edges) - set(LAYER))
    assert unplaced == [], f"modules without a layer: {unplaced}"
    wrong = sorted(
        f"{name} (layer {LAYER[name]}) imports {target} (layer {LAYER[target]})"
        for name, targets in edges.items()
        for target in targets
        if LAYER[target] > LAYER[name]
    )
    assert wrong == [], "\n".join(wrong)


def test_the_documented_imports():
    edges = graph()
    assert {"plotting", "render", "config"} <= edges["run_dir"] and "agent" not in edges["run_dir"]
    assert {"agent", "run_dir", "checkpoint"} <= edges["trainer"]
    assert {"agent", "trainer", "run_dir"} <= edges["rbfdqn"]
    assert edges["presets"] <= {"config", "variants", "errors"}
    assert edges["__main__"] == {"cli"}


def test_no_private_name_crosses_a_module_boundary():
    trees = modules()
    known = set(trees)
    wrong = []
    for name, tree in trees.items():
        imported = set()  # names bound to rbf_tutorial modules or to objects taken from them
        for target, names, line in imports(name, tree, known):
            for taken in names:
                if taken.startswith("_") and not taken.startswith("__"):
                    wrong.append(f"{name}.py:{line} imports {taken} from {target}")
            imported.update(names)
        for node in ast.walk(tree):
            if isinstance(node, (ast.Import, ast.ImportFrom)):
                for alias in node.names:
                    if alias.asname:
                        imported.add(alias.asname)
                    if isinstance(node, ast.ImportFrom) and node.level == 1 and node.module is None:
                        imported.add(alias.name)
            if (
                isinstance(node, ast.Attribute)
                and node.attr.startswith("_")
                and not node.attr.startswith("__")
                and not (isinstance(node.value, ast.Name) and node.value.id in ("self", "cls"))
            ):
                text = ast.unparse(node)
                if isinstance(node.value, ast.Name) and node.value.id in imported:
                    wrong.append(f"{name}.py:{node.lineno} uses {text} of an imported rbf_tutorial name")
                elif (name, text) not in THIRD_PARTY_PRIVATE:
                    wrong.append(f"{name}.py:{node.lineno} uses the private {text} of another object")
    assert wrong == [], "\n".join(wrong)


PRIVATE = re.compile(r"(?<!\bself)(?<!\bcls)\._[a-z]")  # a script's own classes may use their privates


def code_lines():
    for path in sorted((ROOT / "benchmarks").glob("*.py")):
        for number, line in enumerate(path.read_text().splitlines(), 1):
            yield f"{path.relative_to(ROOT)}:{number}", line
    for path in sorted((ROOT / "notebooks").glob("*.ipynb")):
        for index, cell in enumerate(json.loads(path.read_text())["cells"]):
            if cell["cell_type"] == "code":
                source = cell["source"] if isinstance(cell["source"], str) else "".join(cell["source"])
                for number, line in enumerate(source.splitlines(), 1):
                    yield f"{path.relative_to(ROOT)} cell {index} line {number}", line


def test_notebooks_and_benchmarks_use_no_private_attributes():
    lines = list(code_lines())
    assert any("notebooks" in where for where, _ in lines) and any(
        "benchmarks" in where for where, _ in lines
    )
    wrong = [f"{where}: {line.strip()}" for where, line in lines if PRIVATE.search(line.split("#")[0])]
    assert wrong == [], "\n".join(wrong)


def test_the_private_attribute_check_catches_what_it_should():
    assert PRIVATE.search("agent._explore(obs)") and PRIVATE.search("x = agent._modes(False, False)")
    assert not PRIVATE.search("type(agent).__name__") and not PRIVATE.search("agent.explore()")
    assert not PRIVATE.search("self._stop.set()") and PRIVATE.search("myself._x")
    tree = ast.parse("from .agent import _plain_ints\nfrom . import agent\nagent._modes(1)\n")
    assert imports("trainer", tree, {"agent"}) == [("agent", ["_plain_ints"], 1), ("agent", [], 2)]
