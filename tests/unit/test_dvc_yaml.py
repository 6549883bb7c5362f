"""Each dvc.yaml (the default pipeline's and the learned family's, experiments/guided/) lists,
for every stage, each project module its entry module imports; the default one imports no
module of the learned family."""

from __future__ import annotations

import ast

import yaml

from tests.helpers import ROOT

PROJECT_PACKAGES = ("stages", "depthloop")
PIPELINES = ("dvc.yaml", "experiments/guided/dvc.yaml")
LEARNED = "depthloop/learned/"  # the learned family's modules: the opt-in pipeline's only


def module_path(module: str) -> str:
    """``depthloop.io.cityscapes`` -> ``depthloop/io/cityscapes.py`` (a package: its __init__)."""
    path = module.replace(".", "/")
    return f"{path}/__init__.py" if (ROOT / path).is_dir() else f"{path}.py"


def _is_project(module: str | None) -> bool:
    return module is not None and module.split(".")[0] in PROJECT_PACKAGES


def project_imports(module: str, seen: set[str] | None = None) -> set[str]:
    """Module files of this project that ``module`` imports, directly or not (itself included).

    Package ``__init__.py`` files are left out: they import nothing (checked below).
    """
    seen = set() if seen is None else seen
    path = module_path(module)
    if path in seen:
        return seen
    seen.add(path)
    for node in ast.walk(ast.parse((ROOT / path).read_text())):
        if isinstance(node, ast.ImportFrom) and node.module and _is_project(node.module):
            project_imports(node.module, seen)
        elif isinstance(node, ast.Import):
            for alias in node.names:
                if _is_project(alias.name):
                    project_imports(alias.name, seen)
    return {p for p in seen if not p.endswith("__init__.py") or p == path}


def stage_entries(pipelines: tuple[str, ...] = PIPELINES) -> dict[str, tuple[str, list[str]]]:
    """``file:stage`` -> (entry module, deps) for every stage of the ``pipelines``."""
    entries = {}
    for pipeline in pipelines:
        for name, stage in yaml.safe_load((ROOT / pipeline).read_text())["stages"].items():
            stage = stage.get("do", stage)
            entry = stage["cmd"].split("python -m ", 1)[1].split()[0]
            entries[f"{pipeline}:{name}"] = (entry, stage["deps"])
    return entries


def test_every_stage_depends_on_the_modules_it_imports():
    for name, (entry, deps) in stage_entries().items():
        missing = project_imports(entry) - set(deps)
        assert not missing, f"stage {name} imports {sorted(missing)} but does not list them in deps"


def test_stage_deps_list_no_module_the_stage_does_not_import():
    for name, (entry, deps) in stage_entries().items():
        modules = {dep for dep in deps if dep.endswith(".py")}
        extra = modules - project_imports(entry)
        assert not extra, f"stage {name} lists {sorted(extra)} in deps but never imports them"


def test_the_default_pipeline_imports_no_learned_module():
    for name, (entry, _) in stage_entries(("dvc.yaml",)).items():
        learned = sorted(path for path in project_imports(entry) if path.startswith(LEARNED))
        assert not learned, f"stage {name} imports the learned family: {learned}"


def test_the_learned_pipeline_runs_from_the_repository_root():
    # its commands, paths and params are the root's (wdir), so one params.yaml holds every knob
    stages = yaml.safe_load((ROOT / PIPELINES[1]).read_text())["stages"]
    for name, stage in stages.items():
        assert stage.get("do", stage)["wdir"] == "../..", name


def test_stages_run_one_depthloop_entry_each_and_import_no_other_stage():
    for path in sorted((ROOT / "stages").glob("*.py")):
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.ImportFrom) and node.module:
                assert node.module.split(".")[0] != "stages", f"{path.name} imports {node.module}"


def test_the_library_never_imports_the_stages():
    for path in sorted((ROOT / "depthloop").rglob("*.py")):
        for node in ast.walk(ast.parse(path.read_text())):
            names = [node.module] if isinstance(node, ast.ImportFrom) else []
            names += [alias.name for alias in node.names] if isinstance(node, ast.Import) else []
            for name in filter(None, names):
                assert name.split(".")[0] != "stages", f"{path} imports {name}"


def test_package_inits_import_no_project_module_eagerly():
    # an eager import in an __init__ would make every stage depend on the modules it pulls in
    for path in sorted((ROOT / "depthloop").rglob("__init__.py")):
        tree = ast.parse(path.read_text())
        for node in tree.body:
            if isinstance(node, ast.ImportFrom):
                assert not _is_project(node.module), f"{path} imports {node.module} at load time"
            if isinstance(node, ast.Import):
                assert not any(_is_project(a.name) for a in node.names), f"{path} imports eagerly"
