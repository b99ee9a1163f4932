"""The package's declared dependencies against what its code imports, and what importing it does.

Every ``import`` of vivride_ros/ (run time) and of tests/, bench/ and scripts/ (test time) is
read with ``ast`` and classified without asking our own declarations:
- the standard library: ``sys.stdlib_module_names``;
- our own code: ``vivride_ros``, and the helper modules of tests/ and bench/ (a file of that
  name there: pytest's rootdir imports and the benches' ``sys.path`` entries find them);
- a ROS package: the ament index lists it (the messages of vivride_msgs included);
- anything else: the installed distribution that provides it
  (``importlib.metadata.packages_distributions``, so ``yaml`` is PyYAML).
Run-time Python imports must be in pyproject.toml's ``dependencies``, test-time ones there or in
its ``test`` extra; ROS imports in package.xml (``depend``/``exec_depend``, and ``test_depend``
for the tests). Whatever is declared must be imported (or, for the colcon tools, run). Message
packages that a recording names are imported by name at run time (``bag.msgdefs``): those are
the recording's, not dependencies. Oracle for the BLAS threads: OpenBLAS's own thread count.
"""

from __future__ import annotations

import ast
import fnmatch
import json
import os
import re
import sys
import tomllib
import xml.etree.ElementTree as ET
from functools import cache
from importlib.metadata import packages_distributions
from pathlib import Path

import pytest
from packaging.requirements import Requirement
from packaging.utils import canonicalize_name

from _blas import openblas_threads
from conftest import ROOT, run
from vivride_ros.blas import single_thread_blas, single_thread_environment

RUNTIME_DIRS = ("vivride_ros",)
TEST_DIRS = ("tests", "bench", "scripts")
#: rosdep keys whose name is not ``python3-<distribution>`` (ros/rosdistro rosdep/python.yaml).
ROSDEP_KEYS = {"pyyaml": "python3-yaml", "rosbags": "python3-rosbags-pip",
               "duckdb": "python-duckdb-pip", "mcap-ros2-support": "mcap-ros2-support"}
#: Test-extra tools that the tests run as programs rather than import: (name pattern, the file
#: that runs them, the word it runs them by).
RUN_BY_TESTS = (("colcon-*", "tests/test_colcon.py", '"colcon"'),
                ("pytest-xdist", "scripts/test.sh", "--dist loadfile"))


@cache
def _imports(dirs: tuple[str, ...]) -> dict[str, set[str]]:
    """Top-level module -> the files that import it (absolute imports only; read once)."""
    found: dict[str, set[str]] = {}
    for d in dirs:
        for path in sorted((ROOT / d).rglob("*.py")):
            for node in ast.walk(ast.parse(path.read_text(), str(path))):
                if isinstance(node, ast.Import):
                    names = [a.name for a in node.names]
                elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
                    names = [node.module]
                else:
                    continue
                for name in names:
                    found.setdefault(name.split(".")[0], set()).add(str(path.relative_to(ROOT)))
    return found


@cache
def _local_modules() -> frozenset[str]:
    return frozenset(p.stem for d in TEST_DIRS for p in (ROOT / d).rglob("*.py"))


@cache
def _distributions() -> dict[str, list[str]]:
    return packages_distributions()


@cache
def _ros_packages() -> frozenset[str]:
    from ament_index_python.packages import get_packages_with_prefixes

    return frozenset(get_packages_with_prefixes())


@cache
def _classify(dirs: tuple[str, ...]) -> tuple[dict[str, set[str]], dict[str, set[str]]]:
    """(ROS package -> files, distribution -> files) of the third-party imports of ``dirs``;
    fails on a module that nothing installed provides."""
    modules = _imports(dirs)
    dists = _distributions()
    ros: dict[str, set[str]] = {}
    pypi: dict[str, set[str]] = {}
    unknown = []
    for mod, files in modules.items():
        if mod in sys.stdlib_module_names or mod == "vivride_ros" or mod in _local_modules():
            continue
        if mod in _ros_packages():
            ros.setdefault(mod, set()).update(files)
        elif mod in dists:
            for dist in dists[mod]:
                pypi.setdefault(canonicalize_name(dist), set()).update(files)
        else:
            unknown.append(f"{mod} ({sorted(files)[0]})")
    assert not unknown, f"imported, but no installed distribution or ROS package provides: {unknown}"
    return ros, pypi


def _requirements(key: str) -> dict[str, Requirement]:
    project = tomllib.loads((ROOT / "pyproject.toml").read_text())
    if key == "build":
        specs = project["build-system"]["requires"]
    elif key == "runtime":
        specs = project["project"]["dependencies"]
    else:
        specs = project["project"]["optional-dependencies"][key]
    reqs = [Requirement(s) for s in specs]
    return {canonicalize_name(r.name): r for r in reqs}


@cache
def _package_xml() -> tuple[dict[str, set[str]], dict[str, list[str]]]:
    """(tag -> names: depend, exec_depend, test_depend; comment -> the names it says have no
    rosdep key, for the run-time comment and the test comment)."""
    parser = ET.XMLParser(target=ET.TreeBuilder(insert_comments=True))
    root = ET.parse(ROOT / "package.xml", parser).getroot()
    tags = {t: {e.text.strip() for e in root.findall(t)} for t in ("depend", "exec_depend", "test_depend")}
    no_key: dict[str, list[str]] = {}
    for c in root.iter(ET.Comment):
        m = re.search(r"No rosdep\s+key\s+exists\s+for:\s*([^(]*)\(", c.text or "")
        if m:
            kind = "test" if "test" in c.text else "runtime"
            no_key[kind] = [n.strip() for n in m.group(1).replace("\n", " ").split(",")]
    return tags, no_key


def _ros_declared(test: bool) -> set[str]:
    tags, _ = _package_xml()
    return tags["depend"] | tags["exec_depend"] | (tags["test_depend"] if test else set())


def _where(found: dict[str, set[str]], names: set[str]) -> list[str]:
    return [f"{n} (imported by {', '.join(sorted(found[n])[:3])})" for n in sorted(names)]


def test_every_third_party_import_is_declared(ros_env: None) -> None:
    ros, pypi = _classify(RUNTIME_DIRS)
    runtime = set(_requirements("runtime"))
    assert not set(pypi) - runtime, \
        f"imported by vivride_ros but not in pyproject.toml's dependencies: {_where(pypi, set(pypi) - runtime)}"
    assert not set(ros) - _ros_declared(test=False), \
        f"imported by vivride_ros but not in package.xml: {_where(ros, set(ros) - _ros_declared(False))}"
    t_ros, t_pypi = _classify(TEST_DIRS)
    test = runtime | set(_requirements("test"))
    assert not set(t_pypi) - test, \
        f"imported by the tests or benches but not declared (test extra): {_where(t_pypi, set(t_pypi) - test)}"
    assert not set(t_ros) - _ros_declared(test=True), \
        f"imported by the tests but not in package.xml: {_where(t_ros, set(t_ros) - _ros_declared(True))}"


def test_every_declared_dependency_is_imported(ros_env: None) -> None:
    ros, pypi = _classify(RUNTIME_DIRS)
    t_ros, t_pypi = _classify(TEST_DIRS)
    runtime, test = set(_requirements("runtime")), set(_requirements("test"))
    assert not runtime - set(pypi), f"declared but not imported by vivride_ros: {sorted(runtime - set(pypi))}"
    assert not runtime & test, f"in both dependencies and the test extra: {sorted(runtime & test)}"
    for pattern, path, word in RUN_BY_TESTS:
        assert word in (ROOT / path).read_text(), f"{path} no longer runs {word} ({pattern})"
    run_only = {n for n in test if any(fnmatch.fnmatch(n, p) for p, _, _ in RUN_BY_TESTS)}
    unused = test - set(t_pypi) - run_only
    assert not unused, f"in the test extra but not imported by the tests or benches: {sorted(unused)}"
    tags, _ = _package_xml()
    ros_runtime = {n for n in tags["depend"] | tags["exec_depend"] if n in _ros_packages()}
    assert not ros_runtime - set(ros), f"package.xml depends, vivride_ros never imports: {sorted(ros_runtime - set(ros))}"
    ros_test = {n for n in tags["test_depend"] if n in _ros_packages()}
    assert not ros_test - set(t_ros), f"package.xml test_depends, no test imports: {sorted(ros_test - set(t_ros))}"
    assert not ros_test & ros_runtime


def test_package_xml_names_the_rosdep_key_of_each_python_dependency_or_that_none_exists() -> None:
    tags, no_key = _package_xml()

    def key(name: str) -> str:
        return ROSDEP_KEYS.get(name, f"python3-{name}")

    for kind, where in (("runtime", tags["depend"] | tags["exec_depend"]), ("test", tags["test_depend"])):
        names = set(_requirements(kind))
        missing = [n for n in sorted(names) if key(n) not in where
                   and not any(fnmatch.fnmatch(n, p) for p in no_key.get(kind, []))]
        assert not missing, f"{kind} dependencies with neither a rosdep key in package.xml nor a " \
                            f"'No rosdep key exists for:' entry: {missing}"
        listed = [p for p in no_key.get(kind, []) if not any(fnmatch.fnmatch(n, p) for n in names)]
        assert not listed, f"package.xml says no rosdep key for {listed}, which are not {kind} dependencies"
        extra = {k for k in where if k not in _ros_packages()} - {key(n) for n in names}
        assert not extra, f"rosdep keys in package.xml for no {kind} dependency of pyproject.toml: {sorted(extra)}"


def test_the_lock_pins_every_declared_requirement_within_its_specifier(ros_env: None) -> None:
    pins = {}
    for line in (ROOT / "requirements.lock").read_text().splitlines():
        if line and not line.startswith("#"):
            name, version = line.split("==")
            pins[canonicalize_name(name)] = version
    for kind in ("build", "runtime", "test"):
        for name, req in _requirements(kind).items():
            assert name in pins, f"{kind} requirement {req} is not in requirements.lock"
            assert req.specifier.contains(pins[name], prereleases=True), \
                f"requirements.lock pins {name}=={pins[name]}, pyproject.toml asks for {req}"
    # The ROS packages come as the ros-<name> wheels (vivride_msgs is built by scripts/setup.sh).
    tags, _ = _package_xml()
    ros = {n for n in tags["depend"] | tags["exec_depend"] | tags["test_depend"]
           if n in _ros_packages() and n != "vivride_msgs"}
    assert ros and not [n for n in ros if canonicalize_name(f"ros-{n}") not in pins]


_CHILD = """
import json, os, sys
sys.path.insert(0, {tests!r})
from _blas import openblas_threads
{code}
print(json.dumps({{"env": {{k: os.environ.get(k) for k in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS",
                                                      "MKL_NUM_THREADS")}},
                  "threads": openblas_threads()}}))
"""


def _child(code: str, **env: str) -> dict:
    clean = {k: v for k, v in os.environ.items()
             if k not in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS")}
    res = run([sys.executable, "-c", _CHILD.format(tests=str(ROOT / "tests"), code=code)],
              timeout=60, env={**clean, **env})
    assert res.returncode == 0, res.stderr
    return json.loads(res.stdout.splitlines()[-1])


def test_importing_the_package_leaves_the_blas_threads_alone() -> None:
    got = _child("import vivride_ros.cli, vivride_ros.pipeline  # the numerics and the CLI module")
    assert got["env"] == dict.fromkeys(got["env"])
    if got["threads"] is None or len(os.sched_getaffinity(0)) < 2:
        pytest.skip("numpy's BLAS is not the bundled OpenBLAS, or one CPU: nothing to tell apart")
    assert got["threads"] > 1  # OpenBLAS's own default: one thread per CPU


def test_the_command_line_asks_for_one_blas_thread_before_anything_loads_numpy() -> None:
    # main() up to its parser (stopped there, so that numpy is first loaded afterwards, as by a
    # subcommand; the parser's imports would cost seconds here)
    got = _child("import vivride_ros.cli as cli\n"
                 "def stop():\n    raise SystemExit(0)\n"
                 "cli.build_parser = stop\n"
                 "try:\n    cli.main(['--version'])\nexcept SystemExit:\n    pass")
    assert got["env"] == dict.fromkeys(got["env"], "1")
    assert got["threads"] in (1, None)


def test_a_users_own_blas_thread_choice_is_kept() -> None:
    env = {"OPENBLAS_NUM_THREADS": "2", "PATH": "/bin"}
    single_thread_blas(env)
    assert env == {"OPENBLAS_NUM_THREADS": "2", "OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1",
                   "PATH": "/bin"}
    assert single_thread_environment({"MKL_NUM_THREADS": "4"}) == {
        "OPENBLAS_NUM_THREADS": "1", "OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "4"}


def test_the_tests_themselves_run_the_blas_threads_the_conftest_asks_for() -> None:
    assert openblas_threads() in (int(os.environ["OPENBLAS_NUM_THREADS"]), None)
