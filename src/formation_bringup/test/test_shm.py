"""formation_bringup.shm: which /dev/shm segments are a run's zombies (a fake /dev/shm)."""

from __future__ import annotations

import os
import time

from formation_bringup import shm


def _touch(folder, name: str, age: float) -> None:
    path = folder / name
    path.write_bytes(b"")
    stamp = time.time() - age
    os.utime(path, (stamp, stamp))


def test_zombies_are_the_unmapped_segments_of_the_domain_and_of_the_run(tmp_path, monkeypatch):
    domain = 5
    port = 7400 + 250 * domain + 11  # a participant's unicast port in domain 5
    other = 7400 + 250 * 6 + 11
    monkeypatch.setattr(shm, "SHM", tmp_path)
    monkeypatch.setattr(shm, "mapped_segments", lambda: {f"fastrtps_port{port + 2}", "sem.fastrtps_port7000_mutex"})
    began = time.time() - 60
    for name, age in [
        (f"fastrtps_port{port}", 30),  # killed process of the run: zombie
        (f"fastrtps_port{port}_el", 30),
        (f"sem.fastrtps_port{port}_mutex", 30),
        (f"fastrtps_port{port}", 30),
        (f"fastrtps_port{port + 2}", 30),  # mapped by a live process
        (f"fastrtps_port{port + 2}_el", 30),
        (f"fastrtps_port{port + 4}", 0),  # too young: a participant starting
        (f"fastrtps_port{other}", 30),  # another domain's
        ("fastrtps_0123456789abcdef", 30),  # a participant segment created during the run
        ("fastrtps_fedcba9876543210", 600),  # older than the run: not its
        ("fastrtps_port7000", 30),  # not a domain port, mapped (its semaphore is)
    ]:
        _touch(tmp_path, name, age)
    assert [p.name for p in shm.zombies(domain, began)] == [
        "fastrtps_0123456789abcdef",
        f"fastrtps_port{port}",
        f"fastrtps_port{port}_el",
        f"sem.fastrtps_port{port}_mutex",
    ]
    assert shm.domain_of(f"fastrtps_port{other}_el") == 6 and shm.domain_of("fastrtps_port7000") is None
    removed = shm.remove_zombies(domain, began)
    assert len(removed) == 4 and not (tmp_path / f"fastrtps_port{port}").exists()
    assert (tmp_path / f"fastrtps_port{port + 2}").exists() and (tmp_path / f"fastrtps_port{other}").exists()
