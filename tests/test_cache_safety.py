"""The generated-code cache holds code that is imported and pickles that numba unpickles: it is used
only from a directory private to the user (owned by them, not a link, not writable by others)."""
import os
import stat

import pytest

from epframework.engine import codegen
from epframework.errors import RunError


@pytest.fixture(autouse=True)
def _fresh(monkeypatch, tmp_path):
    monkeypatch.setattr(codegen, "_fallback", None)
    monkeypatch.delenv("NUMBA_CACHE_DIR", raising=False)
    monkeypatch.delenv("EPFRAMEWORK_CACHE_DIR", raising=False)
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "xdg"))
    monkeypatch.setenv("TMPDIR", str(tmp_path / "tmp"))
    (tmp_path / "tmp").mkdir()
    monkeypatch.setattr(codegen.tempfile, "tempdir", None)  # re-read TMPDIR


def _mode(p):
    return stat.S_IMODE(os.lstat(p).st_mode)


def test_a_new_cache_directory_is_private(tmp_path):
    d = codegen.cache_dir()
    assert d == tmp_path / "xdg" / "epframework" / "schemes"
    assert _mode(d) & 0o077 == 0 and _mode(d / "__pycache__") & 0o077 == 0


@pytest.mark.parametrize("where", ["schemes", "schemes/__pycache__"])
def test_a_named_directory_writable_by_others_is_refused(tmp_path, monkeypatch, where):
    root = tmp_path / "shared"
    (root / "schemes" / "__pycache__").mkdir(parents=True)
    os.chmod(root / where, 0o777)
    monkeypatch.setenv("EPFRAMEWORK_CACHE_DIR", str(root))
    with pytest.raises(RunError, match="writable by others") as e:
        codegen.cache_dir()
    assert "\n" not in str(e.value) and "EPFRAMEWORK_CACHE_DIR" in str(e.value)


def test_a_named_directory_that_is_a_link_is_refused(tmp_path, monkeypatch):
    real = tmp_path / "real"
    (real / "__pycache__").mkdir(parents=True, mode=0o700)
    (tmp_path / "named").mkdir()
    os.symlink(real, tmp_path / "named" / "schemes")
    monkeypatch.setenv("EPFRAMEWORK_CACHE_DIR", str(tmp_path / "named"))
    with pytest.raises(RunError, match="symbolic link"):
        codegen.cache_dir()


def test_a_named_path_that_is_a_file_is_refused_in_one_line(tmp_path, monkeypatch):
    (tmp_path / "named").mkdir()
    (tmp_path / "named" / "schemes").write_text("not a directory")
    monkeypatch.setenv("EPFRAMEWORK_CACHE_DIR", str(tmp_path / "named"))
    with pytest.raises(RunError, match="EPFRAMEWORK_CACHE_DIR") as e:
        codegen.cache_dir()
    assert "\n" not in str(e.value)


@pytest.mark.skipif(not hasattr(os, "getuid") or os.getuid() != 0, reason="needs root to chown")
def test_a_directory_owned_by_another_user_is_refused(tmp_path, monkeypatch):
    root = tmp_path / "theirs"
    (root / "schemes" / "__pycache__").mkdir(parents=True, mode=0o700)
    os.chown(root / "schemes", 4242, 4242)
    monkeypatch.setenv("EPFRAMEWORK_CACHE_DIR", str(root))
    with pytest.raises(RunError, match="owned by another user"):
        codegen.cache_dir()


def test_unsafe_default_directories_fall_back_to_a_private_one_for_the_process(tmp_path, capsys):
    """The attack of the temporary-directory fallback: ~/.cache cannot be used and the shared
    ``$TMPDIR/epframework-UID`` was planted (mode 777, a pickle in its __pycache__)."""
    (tmp_path / "xdg").write_text("a file, so ~/.cache/epframework cannot be created")
    planted = tmp_path / "tmp" / f"epframework-{os.getuid()}" / "schemes"
    (planted / "__pycache__").mkdir(parents=True)
    os.chmod(planted, 0o777)
    (planted / "__pycache__" / "evil.nbi").write_bytes(b"planted")
    d = codegen.cache_dir()
    assert d != planted and not str(d).startswith(str(planted))
    assert _mode(d) & 0o077 == 0 and _mode(d / "__pycache__") & 0o077 == 0
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "EPFRAMEWORK_CACHE_DIR" in err
    assert codegen.cache_dir() == d  # one directory per process, and one message
    assert capsys.readouterr().err == ""
