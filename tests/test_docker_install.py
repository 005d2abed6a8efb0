"""The Docker image without a Docker engine: docker/install.sh (what the Dockerfile RUNs) runs on a clean
clone, and the Dockerfile, compose file and docker/README.md commands are checked statically.

The install run: a clone of the repository (its committed files, with the working copy's docker/ over
them) and a fresh venv whose base packages are the project venv's (a .pth file plays the wheel cache, so
pip resolves the pins without downloading 1.2 GB); install.sh's steps 2, 3 and 5 then run for real:
`make bootstrap` pip-installs into that venv, `make build` runs colcon into a workspace under tmp, and
the verify step checks every pin, `pip check`, the interfaces and an offline experiment.
"""

from __future__ import annotations

import os
import pathlib
import re
import shlex
import shutil
import subprocess
import sys

import pytest
import yaml

ROOT = pathlib.Path(__file__).resolve().parents[1]
DOCKER = ROOT / "docker"


# The image installs Jazzy: the install runs on the project's Jazzy venv, whichever distribution this pass
# tests (CI's Jazzy pass bootstraps it first).
JAZZY_VENV = ROOT / ".venv" / "jazzy"
JAZZY_SITE = JAZZY_VENV / "lib" / f"python{sys.version_info.major}.{sys.version_info.minor}" / "site-packages"


def clean_env(home: pathlib.Path) -> dict[str, str]:
    """An environment without the project's venv, overlay or Python paths: only the ROS 2 wheels of the
    project's Jazzy venv as the underlay (as /opt/ros would be)."""
    assert JAZZY_SITE.is_dir(), f"no Jazzy venv to install the image's pins from: run make bootstrap ({JAZZY_VENV})"
    venv = JAZZY_VENV
    env = {k: v for k, v in os.environ.items() if not k.startswith(("ILC_", "AMENT_", "COLCON_", "CMAKE_"))
           and k not in ("PYTHONPATH", "VIRTUAL_ENV", "LD_LIBRARY_PATH")}
    env["PATH"] = "/usr/local/bin:/usr/bin:/bin"
    env["AMENT_PREFIX_PATH"] = env["CMAKE_PREFIX_PATH"] = str(venv)
    # the wheels' libraries, which their bootstrapper finds only under its own sys.prefix
    site = JAZZY_SITE
    env["LD_LIBRARY_PATH"] = ":".join([str(venv / "lib"), *map(str, sorted(site.glob("ros_*.libs")))])
    env["HOME"] = str(home)
    env["ROS_DISTRO"] = "jazzy"
    return env


def clone(tmp_path: pathlib.Path) -> pathlib.Path:
    repo = tmp_path / "repo"
    subprocess.run(["git", "clone", "-q", str(ROOT), str(repo)], check=True, timeout=120)
    shutil.rmtree(repo / "docker")
    shutil.copytree(DOCKER, repo / "docker", symlinks=True)
    return repo


def venv_on_project_packages(path: pathlib.Path) -> pathlib.Path:
    subprocess.run([sys.executable, "-m", "venv", str(path)], check=True, timeout=120)
    site = path / "lib" / f"python{sys.version_info.major}.{sys.version_info.minor}" / "site-packages"
    # addsitedir: the Jazzy venv's own .pth files (the ROS wheels' library paths) apply too
    (site / "_project_packages.pth").write_text(f"import site; site.addsitedir({str(JAZZY_SITE)!r})\n")
    # console scripts are not shared by a .pth: colcon's, as pip would have written it
    colcon = path / "bin" / "colcon"
    colcon.write_text(f"#!{path}/bin/python\nimport sys\nfrom colcon_core.command import main\nsys.exit(main())\n")
    colcon.chmod(0o755)
    return path


@pytest.mark.timeout(900)
def test_install_script_on_a_clean_clone(tmp_path):
    repo = clone(tmp_path)
    venv = venv_on_project_packages(tmp_path / "venv")
    ws = tmp_path / "ws"
    env = clean_env(tmp_path)
    env.update(ILC_VENV=str(venv), ILC_WS=str(ws), PYTHON=sys.executable)
    done = subprocess.run(["bash", str(repo / "docker" / "install.sh")], cwd=tmp_path, env=env,
                          capture_output=True, text=True, timeout=840)
    assert done.returncode == 0, done.stdout[-3000:] + done.stderr[-6000:]
    for step in ("2/5", "3/5", "4/5 skipped", "5/5", "pins ok, numpy 2.", "done:"):
        assert step in done.stdout + done.stderr, done.stderr[-3000:]
    assert (venv / ".ilc-requirements.sha256").exists()
    assert (ws / "install" / ".ilc-build-stamp").exists()
    assert (ws / "install" / "ilc_nodes" / "lib" / "ilc_nodes" / "learner").exists()
    # the workspace is the clone's, not the project's
    assert str(repo) in (ws / "install" / "ilc_core" / "share" / "ilc_core" / "package.xml").resolve().as_posix()

    # The verify step fails when a pinned package is missing from the venv (as threadpoolctl once was).
    req = repo / "requirements" / "jazzy.txt"
    req.write_text(req.read_text() + "\nilc-no-such-package-for-tests==1.0\n")
    done = subprocess.run(["bash", str(repo / "docker" / "install.sh")], cwd=tmp_path,
                          env=dict(env, ILC_STEPS="verify"), capture_output=True, text=True, timeout=300)
    assert done.returncode != 0
    assert "ilc-no-such-package-for-tests==1.0 (found nothing)" in done.stderr, done.stderr[-2000:]


def dockerfile_instructions() -> list[tuple[str, str]]:
    text = (DOCKER / "Dockerfile").read_text().replace("\\\n", " ")
    out = []
    for line in text.splitlines():
        if line.strip() and not line.lstrip().startswith("#"):
            word, _, rest = line.strip().partition(" ")
            out.append((word.upper(), rest.strip()))
    return out


def test_dockerfile_follows_jazzy_and_runs_the_install_script():
    instr = dockerfile_instructions()
    known = {"FROM", "SHELL", "ENV", "WORKDIR", "COPY", "RUN", "ENTRYPOINT", "CMD", "ARG", "LABEL"}
    assert {w for w, _ in instr} <= known, instr
    assert instr[0] == ("FROM", "ros:jazzy")
    for word, rest in instr:
        if word == "COPY":
            *sources, _dest = rest.split()
            for s in sources:
                assert (ROOT / s).exists(), f"Dockerfile COPY {s}: no such path in the repository"
    runs = " ".join(rest for w, rest in instr if w == "RUN")
    assert "ILC_APT=1 docker/install.sh" in runs and "pip" not in runs.replace("/root/.cache/pip", "")
    entry = [rest for w, rest in instr if w == "ENTRYPOINT"][0]
    assert (ROOT / yaml.safe_load(entry)[0].replace("/ilc_ros/", "")).exists()
    env = " ".join(rest for w, rest in instr if w == "ENV")
    assert "ROS_DISTRO=jazzy" in env and "PYTHON=python3.11" in env


def node_parameters(pkg: str, exe: str) -> set[str]:
    if pkg == "sim_plants":
        from sim_plants.nodes.plant_params import plant_specs

        specs = plant_specs(exe, "x" if exe == "murd" else None, exe == "inkjet_channel")
    else:
        import importlib

        module = importlib.import_module(f"ilc_nodes.{exe}_node")
        specs = getattr(module, "PARAMETERS", None) or module.SPECS
    return {s.name for s in specs}


def check_ros2_run(words: list[str]) -> None:
    """`ros2 run PKG EXE [--ros-args ...]`: the executable exists and every -p names a declared parameter."""
    pkg, exe, rest = words[2], words[3], words[4:]
    setup = (ROOT / "src" / pkg / "setup.py").read_text()
    assert f'"{exe} = ' in setup, f"ros2 run {pkg} {exe}: not a console script of {pkg}"
    declared = node_parameters(pkg, exe)
    for i, w in enumerate(rest):
        if w == "-p":
            name = rest[i + 1].split(":=", 1)[0]
            assert name in declared, f"ros2 run {pkg} {exe}: -p {name} is not a parameter of the node"


def docker_lines() -> list[str]:
    text = (DOCKER / "README.md").read_text()
    lines = []
    for block in re.findall(r"```sh\n(.*?)```", text, re.S):
        lines += [x for x in block.splitlines() if x.strip() and not x.startswith("#")]
    return lines


def test_docker_readme_commands_are_consistent():
    lines = docker_lines()
    assert lines[0] == "docker build -f docker/Dockerfile -t ilc-ros ."
    runs = [shlex.split(x) for x in lines if x.startswith("docker run ")]
    assert len(runs) >= 5
    for words in runs:
        assert "--net=host" in words and "--ipc=host" in words, words
        inner = words[words.index("ilc-ros") + 1:]
        if inner[:2] == ["ros2", "run"]:
            check_ros2_run(inner)
        if "trial_logger" in inner or inner[:3] == ["ros2", "bag", "info"]:
            mount = words[words.index("-v") + 1].split(":")[1]
            target = next(w for w in inner if w.startswith("/ilc_ros/") or w.startswith("output:="))
            assert target.replace("output:=", "").startswith(mount + "/"), f"the bag is not in the volume: {words}"
    compose = [x for x in lines if x.startswith("docker compose")]
    assert compose == ["docker compose -f docker/compose.yaml up"]


def test_compose_file_parses_and_every_node_shares_host_network_and_ipc():
    spec = yaml.safe_load((DOCKER / "compose.yaml").read_text())
    services = spec["services"]
    assert set(services) == {"plant", "learner", "pulse_server", "trial_logger"}
    for name, svc in services.items():
        assert svc["image"] == "ilc-ros" and svc["network_mode"] == "host" and svc["ipc"] == "host", name
        words = shlex.split(svc["command"])
        assert words[:2] == ["ros2", "run"]
        check_ros2_run(words)
    host, container = services["trial_logger"]["volumes"][0].split(":")
    assert (DOCKER / host).resolve() == ROOT / "logs"
    assert f"output:={container}/" in services["trial_logger"]["command"]


def test_ros2_wrapper_refuses_an_unknown_executable_by_name(tmp_path):
    env = dict(os.environ)
    done = subprocess.run([str(DOCKER / "bin" / "ros2"), "run", "ilc_nodes", "lerner"], env=env,
                          capture_output=True, text=True, timeout=30)
    assert done.returncode == 1 and "package 'ilc_nodes' has no executable 'lerner'" in done.stderr
