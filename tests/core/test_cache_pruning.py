"""Numba's source-keyed caches of older source trees are pruned by the warm-up (``python -m offboard.warm``)."""

from __future__ import annotations

import os
from pathlib import Path

from offboard._jit import prune_caches

NOW = 1_000_000_000.0
DAY = 86400.0


def _cache(base: Path, name: str, age_s: float) -> Path:
    d = base / name
    d.mkdir()
    (d / "kernel.nbi").write_text("x")
    os.utime(d, (NOW - age_s, NOW - age_s))
    return d


def test_prune_keeps_the_current_and_the_most_recent_caches_and_deletes_the_rest(tmp_path: Path) -> None:
    current = _cache(tmp_path, "0" * 16, 0.0)
    recent = [_cache(tmp_path, f"{i:016x}", i * DAY) for i in range(1, 4)]
    old = [_cache(tmp_path, f"{i:016x}", i * DAY) for i in range(10, 13)]
    other = tmp_path / "not-a-cache"
    other.mkdir()
    os.utime(other, (NOW - 99 * DAY, NOW - 99 * DAY))
    deleted = prune_caches(current, keep=4, now_s=NOW)
    assert sorted(deleted) == sorted(old)
    assert current.is_dir() and all(d.is_dir() for d in recent) and other.is_dir()
    assert not any(d.exists() for d in old)


def test_prune_leaves_a_cache_used_within_the_hour(tmp_path: Path) -> None:
    current = _cache(tmp_path, "0" * 16, 0.0)
    busy = [_cache(tmp_path, f"{i:016x}", 60.0 * i) for i in range(1, 6)]
    assert prune_caches(current, keep=1, now_s=NOW) == []
    assert all(d.is_dir() for d in busy)
