"""LAMMPS plugins that pycrush builds itself, at first use, and loads into its instances.

The lammps wheel has the PLUGIN package and ships the headers of the LAMMPS it was built
from (``lammps/include/lammps``), so a small style can be compiled against exactly that
LAMMPS and loaded with ``plugin load`` (docs/lammps-pitfalls.md). A plugin is built once per
source and LAMMPS version into a cache folder (``$PYCRUSH_PLUGIN_DIR``, else
``$XDG_CACHE_HOME/pycrush/plugins``, else ``~/.cache/pycrush/plugins``; where that cannot
be written, the temporary folder), compiled to a temporary name and renamed, so concurrent
runs never load a half-written file. It needs a
C++17 compiler (``$CXX``, else ``g++``); without one the feature that needs the plugin
fails with a one-line error saying so, and nothing else is affected.
"""
from __future__ import annotations

import hashlib
import os
import shutil
import subprocess
import tempfile
from pathlib import Path

from .api import EngineError

SOURCES = Path(__file__).with_name("plugins")
# style -> (its category, the source that defines it; one source may define several styles)
PLUGINS = {"skip/frozen/pairs": ("fix", "skip_frozen_pairs.cpp"),
           "near/walls": ("fix", "near_walls.cpp"),
           "rebuild/on/growth": ("fix", "rebuild_on_growth.cpp"),
           "contacts/local/pairlist": ("compute", "pair_list_contacts.cpp"),
           "contact/atom/pairlist": ("compute", "pair_list_contacts.cpp")}


def cache_dir() -> Path:
    if os.environ.get("PYCRUSH_PLUGIN_DIR"):
        return Path(os.environ["PYCRUSH_PLUGIN_DIR"])
    base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(base) / "pycrush" / "plugins"


def _lammps_dir() -> Path:
    import lammps  # noqa: PLC0415 - the engine has imported it already (libmpi preloaded)
    return Path(lammps.__file__).parent


def compile_command(source: Path, target: Path, lammps_dir: Path) -> list[str]:
    """The compiler call: the wheel's headers, mpi.h of the mpich wheel (the LAMMPS headers
    include it), linked against the wheel's liblammps with its folder as rpath."""
    import sys  # noqa: PLC0415
    cxx = os.environ.get("CXX") or "g++"
    return [cxx, "-std=c++17", "-O2", "-fPIC", "-shared", "-DLAMMPS_SMALLBIG",
            f"-I{lammps_dir / 'include' / 'lammps'}", f"-I{Path(sys.prefix) / 'include'}",
            f"-I{SOURCES}",
            str(source), "-o", str(target), f"-L{lammps_dir}", "-llammps",
            f"-Wl,-rpath,{lammps_dir}"]


def plugin_path(style: str, version: str) -> Path:
    """The built plugin of ``style`` for LAMMPS ``version``, compiled now if it is not there."""
    if style not in PLUGINS:
        raise EngineError(f"no pycrush plugin for the style {style!r} (known: {sorted(PLUGINS)})")
    source = SOURCES / PLUGINS[style][1]
    # the build is named by what went into it: the source, the shared headers, the LAMMPS version
    headers = b"".join(h.read_bytes() for h in sorted(SOURCES.glob("*.h")))
    tag = hashlib.sha256(source.read_bytes() + headers + version.encode()).hexdigest()[:12]
    target = cache_dir() / f"{source.stem}-{tag}.so"
    if target.is_file():
        return target
    lammps_dir = _lammps_dir()
    cxx = os.environ.get("CXX") or "g++"
    if shutil.which(cxx) is None:
        raise EngineError(f"the LAMMPS plugin {style} must be compiled once and no C++ compiler "
                          f"was found ({cxx!r}; set CXX): install g++, or leave the option "
                          f"that needs it at its default")
    try:
        target.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(suffix=".so", dir=target.parent)
    except OSError:               # no writable cache (a read-only home): the temp folder
        target = Path(tempfile.gettempdir()) / f"pycrush-plugins-{os.getuid()}" / target.name
        if target.is_file():
            return target
        target.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(suffix=".so", dir=target.parent)
    os.close(fd)
    try:
        done = subprocess.run(compile_command(source, Path(tmp), lammps_dir),
                              capture_output=True, text=True)
        if done.returncode != 0:
            last = (done.stderr.strip().splitlines() or ["no message"])[-1]
            raise EngineError(f"building the LAMMPS plugin {style} failed: {last}")
        os.replace(tmp, target)
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)
    return target


_LOADED: dict[str, Path] = {}   # source -> .so; plugins are global to the process: later
                                # instances have their styles


class LammpsPlugins:
    """The engine's side (a mixin of LammpsEngine): ``load_plugin(style)`` builds (on rank 0,
    the others wait) and loads a pycrush plugin once per process; every instance records the
    ``plugin load`` in its input record, so the record replays in a fresh LAMMPS."""

    def load_plugin(self, style: str) -> None:
        """Make ``style`` available in this instance (with every other style of its source)."""
        if getattr(self, "_plugins", None) is None:
            self._plugins = set()
        if style not in PLUGINS:
            raise EngineError(f"no pycrush plugin for the style {style!r} (known: {sorted(PLUGINS)})")
        category, source = PLUGINS[style]
        if source in self._plugins:
            return
        if source in _LOADED and self.lmp.has_style(category, style):
            self._input.write(f"plugin load {_LOADED[source]}")
            self._plugins.add(source)
            return
        path, error = None, None
        if self.rank == 0:
            try:
                path = plugin_path(style, str(self.version))
            except EngineError as exc:
                error = str(exc)
        if self.comm is not None:
            path, error = self.comm.bcast((path, error), root=0)
        if error:
            raise EngineError(error)
        self.command(f"plugin load {path}")
        _LOADED[source] = Path(path)
        self._plugins.add(source)
