"""What memory this process may still take: the least of the machine's MemAvailable, the address-space limit
(RLIMIT_AS) and the room under its memory cgroups. The particle set's check (`slamcore.session.check_memory`) and
the text readers' bound (`slamcore.inputs`) both ask here."""

from __future__ import annotations

from pathlib import Path

from slamcore.units import size

UNLIMITED = 2**60  # a cgroup v1 limit at or above this is "no limit" (the kernel writes 2^63 rounded to a page)


def _read_int(path: Path) -> int | None:
    try:
        text = path.read_text().strip()
    except (OSError, ValueError):
        return None
    return int(text) if text.isdigit() else None  # "max" (cgroup v2: no limit) or unreadable: None


def _cgroup_limits(proc: Path, cgroup_root: Path) -> list[tuple[int, str]]:
    """Room left under this process's memory cgroup and each of its ancestors: v2 memory.max less memory.current,
    v1 memory.limit_in_bytes less memory.usage_in_bytes."""
    try:
        lines = (proc / "self" / "cgroup").read_text().splitlines()
    except OSError:
        return []
    out = []
    for line in lines:
        _, controllers, rel = (line.split(":", 2) + ["", ""])[:3]
        v2 = controllers == ""
        if not v2 and "memory" not in controllers.split(","):
            continue
        base = cgroup_root if v2 else cgroup_root / "memory"
        limit_name, use_name = ("memory.max", "memory.current") if v2 else ("memory.limit_in_bytes",
                                                                              "memory.usage_in_bytes")
        parts = [q for q in rel.strip("/").split("/") if q]
        for depth in range(len(parts), -1, -1):
            folder = base.joinpath(*parts[:depth])
            limit = _read_int(folder / limit_name)
            if limit is None or limit >= UNLIMITED:
                continue
            used = _read_int(folder / use_name) or 0
            out.append((max(limit - used, 0), f"the cgroup limit {folder / limit_name} ({size(limit)}, "
                                              f"{size(used)} in use)"))
    return out


def memory_limit(proc: str | Path = "/proc", cgroup_root: str | Path = "/sys/fs/cgroup") -> tuple[int, str] | None:
    """The most a new allocation of this process can take, and what sets it: the least of the machine's
    MemAvailable, the address-space limit (RLIMIT_AS, soft) less this process's size, and the room left under its
    memory cgroups (v2 `memory.max`, v1 `memory.limit_in_bytes`, less what they use); None if none is known."""
    import resource

    proc, cgroup_root = Path(proc), Path(cgroup_root)
    found: list[tuple[int, str]] = []
    try:
        with open(proc / "meminfo") as f:
            for line in f:
                if line.startswith("MemAvailable:"):
                    found.append((int(line.split()[1]) * 1024, "MemAvailable"))
                    break
    except (OSError, ValueError, IndexError):
        pass
    soft, _ = resource.getrlimit(resource.RLIMIT_AS)
    if soft != resource.RLIM_INFINITY:
        vm = 0
        try:
            for line in (proc / "self" / "status").read_text().splitlines():
                if line.startswith("VmSize:"):
                    vm = int(line.split()[1]) * 1024
        except (OSError, ValueError, IndexError):
            pass
        found.append((max(soft - vm, 0), f"the address-space limit RLIMIT_AS ({size(soft)}, {size(vm)} in use; "
                                         "ulimit -v)"))
    found += _cgroup_limits(proc, cgroup_root)
    return min(found, key=lambda kv: kv[0]) if found else None


def available_memory() -> int | None:
    """Bytes a new allocation can have here without swapping or being refused (`memory_limit`), None if unknown."""
    limit = memory_limit()
    return None if limit is None else limit[0]
