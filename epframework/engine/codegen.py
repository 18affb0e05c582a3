"""Specialized scheme loops: a scheme's template with a law's pieces, written once to a cache file.

For a scheme template (a module under :mod:`epframework.engine.schemes`, or any module laid out the
same way) and a law (one :class:`~epframework.engine.laws.Piece` per slot), :func:`specialize`

1. rewrites the template's ``# law`` lines into ``from <piece module> import <function> as law_<slot>``
   and its ``# flag`` lines into the law's compile-time switches;
2. names the result by a hash of its text, of the source files of the modules it imports from (engine
   primitives, the pieces' modules) and of the pieces' source code, and writes it once (atomically,
   never overwriting) to the cache directory: ``$EPFRAMEWORK_CACHE_DIR``, else ``$NUMBA_CACHE_DIR/
   epframework``, else ``~/.cache/epframework`` (``$XDG_CACHE_HOME`` respected);
3. imports it. Its functions are ``@njit(cache=True)``: the file's name and modification time never
   change, so numba's disk cache serves the compiled loop to every later process.

Slot names are lowercase without underscores (``onset``, ``renew``); a flag line ``SLOT_ATTRIBUTE``
takes the value of that attribute of the slot's piece (``RENEW_KICKS`` ← ``pieces["renew"].kicks``).

Calls to the pieces are calls to module-level compiled functions, which LLVM inlines: the loop is as
fast as a hand-written one. Nothing here passes compiled functions as arguments or closes over them
(numba cannot cache either).
"""
from __future__ import annotations

import hashlib
import importlib.util
import inspect
import os
import re
import stat
import sys
import tempfile
from pathlib import Path
from types import ModuleType
from typing import Mapping

from ..errors import RunError
from .laws import Piece

_LAW = re.compile(r"^from [\w.]+ import \w+ as law_(\w+)  # law$", re.M)
_FLAG = re.compile(r"^([A-Z][A-Z0-9_]*) = (True|False)  # flag$", re.M)
_loaded: dict[str, ModuleType] = {}


def cache_dir() -> Path:
    """Where generated scheme modules live (created on first use, private to the user).

    The directory holds code that is imported and numba's pickled compilations (``__pycache__``), which
    are unpickled: it is used only when it and its ``__pycache__`` are owned by the user, are not
    symbolic links and are not writable by group or others (:func:`_private`). A directory named by
    ``$EPFRAMEWORK_CACHE_DIR`` that fails this is refused in one line; the default one (``~/.cache``,
    or ``$TMPDIR/epframework-UID`` when that cannot be created) is replaced by a fresh private
    temporary directory for this process (correct, only not shared with later processes)."""
    global _fallback
    env = os.environ.get("EPFRAMEWORK_CACHE_DIR")
    if env:
        d = Path(env) / "schemes"
        try:
            _make_private(d)
        except OSError as e:
            raise RunError(f"EPFRAMEWORK_CACHE_DIR={env}: cannot create {d} ({e.strerror or e})") from None
        why = _unsafe(d) or _unsafe(d / "__pycache__")
        if why:
            raise RunError(f"EPFRAMEWORK_CACHE_DIR={env}: {why}; compiled code is loaded only from a private "
                           f"directory")
        return d
    if os.environ.get("NUMBA_CACHE_DIR"):
        d = Path(os.environ["NUMBA_CACHE_DIR"]) / "epframework"
    else:
        d = Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache") / "epframework"
    uid = os.getuid() if hasattr(os, "getuid") else "user"
    for cand in (d / "schemes", Path(tempfile.gettempdir()) / f"epframework-{uid}" / "schemes"):
        try:
            _make_private(cand)
        except OSError:
            continue
        if not (_unsafe(cand) or _unsafe(cand / "__pycache__")):
            return cand
    if _fallback is None:  # nothing shared is safe: a private directory for this process only
        _fallback = Path(tempfile.mkdtemp(prefix="epframework-schemes-"))
        _make_private(_fallback)
        print(f"epframework: no private cache directory for compiled schemes ({d / 'schemes'}); "
              f"using {_fallback} for this process (set EPFRAMEWORK_CACHE_DIR)", file=sys.stderr)
    return _fallback


_fallback: Path | None = None


def _make_private(d: Path) -> None:
    """Create ``d`` and its ``__pycache__`` (mode 0700 where they are new)."""
    d.mkdir(mode=0o700, parents=True, exist_ok=True)
    (d / "__pycache__").mkdir(mode=0o700, exist_ok=True)


def _unsafe(d: Path) -> str:
    """Why ``d`` may not hold code that is executed or unpickled ('' when it may): a symbolic link, not a
    directory, owned by another user, or writable by group or others."""
    try:
        st = d.lstat()
    except OSError as e:
        return f"{d}: {e.strerror or e}"
    if stat.S_ISLNK(st.st_mode):
        return f"{d} is a symbolic link"
    if not stat.S_ISDIR(st.st_mode):
        return f"{d} is not a directory"
    if hasattr(os, "getuid") and st.st_uid != os.getuid():
        return f"{d} is owned by another user (uid {st.st_uid})"
    if st.st_mode & 0o022:
        return f"{d} is writable by others (mode {stat.S_IMODE(st.st_mode):o})"
    return ""


def template_slots(template: str) -> tuple[list[str], list[str]]:
    """The law slots (``law_<slot>`` imports) and the flag names of a template module's source."""
    src = _template_source(template)
    return _LAW.findall(src), [m.group(1) for m in _FLAG.finditer(src)]


def _template_source(template: str) -> str:
    spec = importlib.util.find_spec(template)
    if spec is None or spec.origin is None:
        raise ImportError(f"scheme template {template!r} not found")
    return Path(spec.origin).read_text(encoding="utf-8")


def flag_value(flag: str, pieces: Mapping[str, Piece]) -> bool:
    """A template flag ``SLOT_ATTRIBUTE`` (e.g. ``RENEW_KICKS``) is the piece attribute of that slot."""
    slot, _, attr = flag.lower().partition("_")
    piece = pieces.get(slot)
    if piece is None or not hasattr(piece, attr):
        raise KeyError(f"template flag {flag}: no slot {slot!r} with attribute {attr!r}")
    return bool(getattr(piece, attr))


def generate(template: str, pieces: Mapping[str, Piece]) -> str:
    """The source of ``template`` specialized for ``pieces`` (slot → Piece)."""
    src = _template_source(template)
    slots = _LAW.findall(src)
    missing = [s for s in slots if s not in pieces]
    if missing:
        raise KeyError(f"scheme template {template} needs law pieces for {missing}")

    def law(m: re.Match) -> str:
        p = pieces[m.group(1)]
        return f"from {p.module} import {p.function} as law_{m.group(1)}  # law"

    src = _LAW.sub(law, src)
    src = _FLAG.sub(lambda m: f"{m.group(1)} = {flag_value(m.group(1), pieces)}  # flag", src)
    return src


_IMPORT = re.compile(r"^\s*from\s+([\w.]+)\s+import\b", re.M)
_NOT_HASHED = ("numba", "numpy", "math")


def _imported_sources(src: str) -> list[bytes]:
    """The source files of the modules ``src`` imports from (engine primitives, piece modules), numba's
    and numpy's aside: a change in any of them, e.g. an edited callee of a piece, gives a new file."""
    out = []
    for mod in sorted(set(_IMPORT.findall(src))):
        if mod.split(".")[0] in _NOT_HASHED:
            continue
        try:
            spec = importlib.util.find_spec(mod)
        except (ImportError, ValueError):  # pragma: no cover - the import of the module itself will say
            continue
        origin = getattr(spec, "origin", None) if spec is not None else None
        if origin and origin.endswith(".py"):
            out.append(Path(origin).read_bytes())
    return out


def _fingerprint(src: str, pieces: Mapping[str, Piece]) -> str:
    """A short hash of the generated text, of the modules it imports from, and of the pieces' source."""
    h = hashlib.sha256(src.encode())
    for text in _imported_sources(src):
        h.update(text)
    for slot in sorted(pieces):
        py = pieces[slot].fn.py_func
        try:
            h.update(inspect.getsource(py).encode())  # an edited piece gives a new file (numba would not notice)
        except OSError:  # pragma: no cover - source not available
            h.update(py.__code__.co_code)
    return h.hexdigest()[:20]


def specialize(template: str, pieces: Mapping[str, Piece]) -> ModuleType:
    """Import (generating it on first use) the module of ``template`` specialized for ``pieces``."""
    src = generate(template, pieces)
    name = f"_ep_{template.rsplit('.', 1)[-1]}_{_fingerprint(src, pieces)}"
    if name in _loaded:
        return _loaded[name]
    path = cache_dir() / f"{name}.py"
    if not path.exists() or path.read_text(encoding="utf-8") != src:
        fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{name}.", suffix=".tmp")
        with os.fdopen(fd, "w", encoding="utf-8") as f:
            f.write(src)
        try:
            if path.exists():  # same name, other text: only after a hash collision or a damaged file
                os.replace(tmp, path)
            else:
                os.link(tmp, path)  # never replaces a file another process wrote (its mtime keys numba's cache)
        except FileExistsError:
            pass
        finally:
            if os.path.exists(tmp):
                os.unlink(tmp)
    spec = importlib.util.spec_from_file_location(name, path)
    assert spec is not None and spec.loader is not None  # a .py path always has a source loader
    mod = importlib.util.module_from_spec(spec)
    sys.modules[name] = mod
    spec.loader.exec_module(mod)
    _loaded[name] = mod
    return mod
