"""Tier 3 harness: a real Blender >= 4.2 driven through subprocess.

Run with the core venv: ``~/.cache/intrinsic-morph/venvs/core/bin/python -m pytest tests/blender``.
Blender is ``$BLENDER`` when set (GUI runs then need ``xvfb-run`` on the host), otherwise
the Debian 13 chroot's Blender 4.3 (``scripts/provision_blender.sh``), run through
``scripts/blender_in_chroot.sh`` with the pytest temp dir bound at the same path.
No Blender is a failure of the tier with the reason, never a skip.

Fixtures:
``blender`` (session)       a ``Blender`` runner: ``.run(args, env=..., gui=False)``,
                            ``.command`` (a program taking Blender arguments), ``.version``.
``built_zip`` (session)     the zip built by ``scripts/build_extension.py --blender``.
``installed_user`` (session) a BLENDER_USER_RESOURCES dir where
                            ``blender --command extension install-file -r user_default -e``
                            installed and enabled that zip.
"""

from __future__ import annotations

import os
import re
import shlex
import shutil
import subprocess
import sys
from dataclasses import dataclass, field
from pathlib import Path

import pytest
from tier3 import CHROOT_WRAPPER, REPO_ROOT, SCRIPTS


@dataclass
class Blender:
    """How to start Blender: directly ($BLENDER) or inside the chroot."""

    command: list[str]          # prefix that takes Blender arguments
    gui_prefix: list[str]       # how to run a program under X (see run_under_x)
    binds: list[Path] = field(default_factory=list)
    version: tuple = ()
    in_chroot: bool = False
    gui_missing: list[str] = field(default_factory=list)  # host tools the GUI run lacks

    def env(self, extra: dict | None = None) -> dict:
        env = dict(os.environ)
        env.update(extra or {})
        if self.in_chroot:
            env["INTRINSIC_MORPH_CHROOT_BINDS"] = ":".join(str(b) for b in self.binds)
        return env

    def run(self, args, *, env=None, timeout=300, check=True) -> subprocess.CompletedProcess:
        """Run Blender with ``args``; on failure (when ``check``) fail with its output."""
        return self._run(self.command + [str(a) for a in args], env, timeout, check)

    def run_under_x(self, program, *args, env=None, timeout=300, check=True):
        """Run ``program args`` (e.g. ``sh gui_session.sh``) where an X server runs."""
        args = [str(a) for a in args]
        if self.gui_missing:
            pytest.fail("the GUI check with BLENDER set needs on the host: "
                        + ", ".join(self.gui_missing) + " (xvfb, imagemagick, xdotool)")
        if self.in_chroot:
            command = self.gui_prefix + ["--exec", program, "--", *args]
        else:
            command = self.gui_prefix + [program, *args]
        return self._run(command, env, timeout, check)

    def _run(self, command, env, timeout, check):
        try:
            result = subprocess.run(command, env=self.env(env), cwd=REPO_ROOT, text=True,
                                    capture_output=True, timeout=timeout,
                                    stdin=subprocess.DEVNULL)
        except subprocess.TimeoutExpired as err:
            pytest.fail(f"timed out after {timeout} s: {shlex.join(command)}\n"
                        f"{(err.stdout or '')[-3000:]}\n{(err.stderr or '')[-3000:]}")
        if check and result.returncode != 0:
            pytest.fail(f"exit {result.returncode}: {shlex.join(command)}\n"
                        f"--- stdout ---\n{result.stdout[-4000:]}\n"
                        f"--- stderr ---\n{result.stderr[-4000:]}")
        return result


def _version(command, env) -> tuple:
    try:
        out = subprocess.run(command + ["--version"], env=env, text=True, capture_output=True,
                             timeout=120, stdin=subprocess.DEVNULL)
    except (OSError, subprocess.TimeoutExpired) as err:
        raise RuntimeError(f"cannot run {shlex.join(command)} --version: {err}") from err
    match = re.search(r"Blender (\d+)\.(\d+)\.(\d+)", out.stdout)
    if not match:
        raise RuntimeError(f"{shlex.join(command)} --version printed no Blender version:\n"
                           f"{out.stdout[-2000:]}{out.stderr[-2000:]}")
    return tuple(int(g) for g in match.groups())


@pytest.fixture(scope="session")
def blender(tmp_path_factory) -> Blender:
    """The real Blender of tier 3 (fails the tier with the reason when there is none)."""
    base = tmp_path_factory.getbasetemp()
    if os.environ.get("BLENDER"):
        exe = os.environ["BLENDER"]
        missing = [t for t in ("xvfb-run", "import", "convert", "xdotool") if not shutil.which(t)]
        gui = [] if missing else ["xvfb-run", "-a", "-s", "-screen 0 1280x800x24"]
        runner = Blender([exe], gui, version=_version([exe], dict(os.environ)),
                         gui_missing=missing)
    else:
        if not CHROOT_WRAPPER.is_file():
            pytest.fail(f"missing {CHROOT_WRAPPER}")
        runner = Blender([str(CHROOT_WRAPPER)],
                         [str(CHROOT_WRAPPER), "--xvfb"],
                         binds=[base], in_chroot=True)
        try:
            runner.version = _version(runner.command, runner.env())
        except RuntimeError as err:
            pytest.fail(f"tier 3 cannot run: no usable Blender. Set BLENDER or provision the "
                        f"chroot (bash scripts/setup.sh --tiers blender). {err}")
    if runner.version < (4, 2, 0):
        pytest.fail(f"tier 3 needs Blender >= 4.2, found {runner.version}")
    return runner


@pytest.fixture(scope="session")
def built_zip(blender, tmp_path_factory) -> Path:
    """dist zip built by scripts/build_extension.py with this Blender's builder."""
    out = tmp_path_factory.mktemp("dist")
    stage = tmp_path_factory.mktemp("stage") / "intrinsic_morph"
    command = [sys.executable, str(SCRIPTS / "build_extension.py"), "--blender",
               blender.command[0], "--output-dir", str(out), "--stage-dir", str(stage)]
    if len(blender.command) != 1:
        pytest.fail("build_extension.py --blender needs a single program")
    blender._run(command, None, 300, True)
    zips = sorted(out.glob("intrinsic_morph-*.zip"))
    assert len(zips) == 1, f"expected one zip in {out}, found {zips}"
    return zips[0]


@pytest.fixture(scope="session")
def installed_user(blender, built_zip, tmp_path_factory) -> Path:
    """A user resources dir with the zip installed (and enabled) by Blender's CLI."""
    user = tmp_path_factory.mktemp("user")
    result = blender.run(["--command", "extension", "install-file", "-r", "user_default",
                          "-e", built_zip], env={"BLENDER_USER_RESOURCES": str(user)})
    output = result.stdout + result.stderr
    assert 'Installed "intrinsic_morph"' in output, output
    # A failing register() prints this (the CLI still exits 0 and says Installed).
    assert "Exception in module" not in output and "Traceback" not in output, output
    return user
