"""The on-disk cache of compiled kernels: where it lives, that it fills, and that it can be turned off."""

import os
import subprocess
import sys

from jaxworm.io import compile_cache

SNIPPET = ("from jaxworm.io import compile_cache; print(compile_cache.enable()); import jax, jax.numpy as jnp; "
           "print(float(jax.jit(lambda x: (x * 2.0 + 1.0).sum())(jnp.arange(5.0))))")


def _process(env):
    full = {k: v for k, v in os.environ.items() if not k.startswith("JAX_")}
    full.update(env)
    out = subprocess.run([sys.executable, "-c", SNIPPET], env=full, capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    return out


def _run(env):
    return _process(env).stdout.split()


def test_a_process_stores_its_compiled_programs_and_a_second_gives_the_same_result(tmp_path):
    env = {compile_cache.ENV_DIR: str(tmp_path / "xla"), "JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS": "0"}
    first = _run(env)
    assert first[0] == str(tmp_path / "xla")
    entries = list((tmp_path / "xla").iterdir())
    assert entries  # the program was written
    second = _run(env)
    assert second == first
    assert sorted(p.name for p in (tmp_path / "xla").iterdir()) == sorted(p.name for p in entries)  # loaded, not added


def test_the_cache_can_be_turned_off(tmp_path, monkeypatch):
    for off in ("off", "0", "none", ""):
        monkeypatch.setenv(compile_cache.ENV_DIR, off)
        assert compile_cache.cache_dir() is None
    assert _run({compile_cache.ENV_DIR: "off", "HOME": str(tmp_path)})[0] == "None"
    assert not (tmp_path / ".cache").exists()


def test_the_default_folder_is_the_users_cache(monkeypatch, tmp_path):
    monkeypatch.delenv(compile_cache.ENV_DIR, raising=False)
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path))
    assert compile_cache.cache_dir() == tmp_path / "jaxworm" / "xla"


def test_an_unwritable_folder_leaves_the_cache_off(tmp_path, monkeypatch):
    blocker = tmp_path / "file"
    blocker.write_text("not a folder")
    monkeypatch.setenv(compile_cache.ENV_DIR, str(blocker / "xla"))
    monkeypatch.delenv("JAX_COMPILATION_CACHE_DIR", raising=False)  # the test session's own cache
    assert compile_cache.enable() is None


def test_an_entry_torn_by_a_killed_writer_is_dropped_not_warned_about(tmp_path):
    env = {compile_cache.ENV_DIR: str(tmp_path / "xla"), "JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS": "0"}
    first = _run(env)
    entry = sorted((tmp_path / "xla").glob("*-cache"))[0]
    data = entry.read_bytes()
    entry.write_bytes(data[: len(data) // 2])  # what a process killed in the middle of its write leaves
    out = _process(env)
    assert out.stdout.split() == first
    assert "Error reading persistent compilation cache" not in out.stderr
    assert entry.read_bytes() == data  # written again whole


def test_jaxs_own_setting_is_kept_and_its_folder_checked(tmp_path):
    own = tmp_path / "own"
    env = {compile_cache.ENV_DIR: str(tmp_path / "ours"), "JAX_COMPILATION_CACHE_DIR": str(own),
           "JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS": "0"}
    first = _run(env)
    assert first[0] == str(own) and not (tmp_path / "ours").exists()
    entry = sorted(own.glob("*-cache"))[0]
    entry.write_bytes(entry.read_bytes()[:10])
    out = _process(env)
    assert out.stdout.split() == first and "Error reading persistent compilation cache" not in out.stderr


def test_a_look_reads_only_the_entries_written_since_the_last_one(tmp_path):
    folder = tmp_path / "xla"
    folder.mkdir()
    old, new = folder / "a-cache", folder / "b-cache"
    old.write_bytes(b"not an executable")
    os.utime(old, (1e9, 1e9))  # written before the last look (the marker below)
    (folder / compile_cache.CHECKED_MARKER).touch()
    os.utime(folder / compile_cache.CHECKED_MARKER, (1.5e9, 1.5e9))
    new.write_bytes(b"torn")
    written = new.stat().st_mtime
    assert compile_cache.drop_torn_entries(folder) == [new]
    assert old.exists()  # not read again
    marker_time = (folder / compile_cache.CHECKED_MARKER).stat().st_mtime
    assert written - 1.0 <= marker_time <= written + 60.0  # the marker now says when this look began
    new.write_bytes(b"torn again")  # written after this look began
    assert compile_cache.drop_torn_entries(folder) == [new]
