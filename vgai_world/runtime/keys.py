"""The Zenoh key layout of a run: key builders and parsers for the world, agents, hosts and
recorders, and the host names that say which agents a host batches (layout in ``protocol``'s
docstring, the wire contract)."""

from __future__ import annotations

import re
from collections.abc import Sequence

from vgai_world.runtime.envelope import VERSION, ProtocolError

ROOT = f"vgai/@v{VERSION}"
AGENT_LEAVES = ("alive", "obs", "inbox", "action", "outbox")
WORLD_LEAVES = ("alive", "config", "ids", "state", "links", "end")
HOST_LEAVES = ("alive", "inbox", "obs", "reply")
"""Leaves of ``host/<h>/``: the host's liveliness token and its batch keys."""
PAIRS = {"reply": ("outbox", "action")}
"""Batch key -> the agent leaves of its two halves, in order (``encode_pair``). A host answers
a step with one ``reply`` (its agents' outboxes, then their actions: one sample and one world
callback per host and step, not two). The world's side stays two batches, ``inbox`` then
``obs``, so that a host decodes its inboxes while the world still renders; one pair there
measured slower (BENCHMARKS.md, "Agents stepped together")."""
BATCH_LEAVES = {"inbox": ("inbox",), "obs": ("obs",), **PAIRS}
"""Batch key -> the agent leaves it carries: one for a plain batch, two for a pair."""

_RUN_RE = re.compile(r"^[A-Za-z0-9_-]{1,64}$")


def check_run(run: str) -> str:
    if not isinstance(run, str) or not _RUN_RE.match(run):
        raise ProtocolError(f"run id {run!r}: use 1-64 characters from [A-Za-z0-9_-]")
    return run


def agent_key(run: str, i: int, leaf: str) -> str:
    """``vgai/@v1/<run>/agent/<i>/<leaf>``."""
    if leaf not in AGENT_LEAVES:
        raise ProtocolError(f"agent key leaf {leaf!r}: use one of {AGENT_LEAVES}")
    return f"{ROOT}/{check_run(run)}/agent/{int(i)}/{leaf}"


def agents_wildcard(run: str, leaf: str) -> str:
    """``vgai/@v1/<run>/agent/*/<leaf>``: every agent's ``leaf`` key."""
    if leaf not in AGENT_LEAVES:
        raise ProtocolError(f"agent key leaf {leaf!r}: use one of {AGENT_LEAVES}")
    return f"{ROOT}/{check_run(run)}/agent/*/{leaf}"


def world_key(run: str, leaf: str) -> str:
    """``vgai/@v1/<run>/world/<leaf>``."""
    if leaf not in WORLD_LEAVES:
        raise ProtocolError(f"world key leaf {leaf!r}: use one of {WORLD_LEAVES}")
    return f"{ROOT}/{check_run(run)}/world/{leaf}"


def run_root(run: str) -> str:
    """``vgai/@v1/<run>``: the key space of one run (``run_root(run) + "/**"`` is all of it)."""
    return f"{ROOT}/{check_run(run)}"


RECORDER_LEAVES = ("alive", "summary", "malformed")


def recorder_key(run: str, leaf: str = "alive") -> str:
    """``vgai/@v1/<run>/recorder/<leaf>``: a recorder's liveliness token (``alive``) or the
    topic of its summary document (``summary``) or of payloads it could not decode
    (``malformed``) in the recording."""
    if leaf not in RECORDER_LEAVES:
        raise ProtocolError(f"recorder key leaf {leaf!r}: use one of {RECORDER_LEAVES}")
    return f"{run_root(run)}/recorder/{leaf}"


def parse_agent_key(key: str, run: str, leaf: str) -> int:
    """The agent index of ``vgai/@v1/<run>/agent/<i>/<leaf>``; ProtocolError otherwise."""
    prefix, suffix = f"{ROOT}/{run}/agent/", f"/{leaf}"
    if not (key.startswith(prefix) and key.endswith(suffix)):
        raise ProtocolError(f"key {key!r} is not {prefix}<i>{suffix}")
    mid = key[len(prefix):-len(suffix)]
    if not mid.isdigit() or (len(mid) > 1 and mid[0] == "0"):
        raise ProtocolError(f"key {key!r}: agent index {mid!r} is not a decimal integer")
    return int(mid)


HOST_PREFIX = "agents"
"""Host names are ``agents-...`` (``host_name``): the same as the host's Zenoh user."""


def host_name(ids: Sequence[int] | None) -> str:
    """The name of the host of ``ids``: ``agents-0-4`` for 0..3, ``agents-1_5_7``, ``agents-3``
    for one agent, or ``agents`` (None: a host that claims its ids, which takes no batches)."""
    if ids is None:
        return HOST_PREFIX
    ids = sorted(int(i) for i in ids)
    if not ids:
        raise ProtocolError("a host needs at least one agent id")
    if len(ids) > 1 and ids == list(range(ids[0], ids[-1] + 1)):
        return f"{HOST_PREFIX}-{ids[0]}-{ids[-1] + 1}"
    return f"{HOST_PREFIX}-" + "_".join(map(str, ids))


_HOST_RANGE = re.compile(r"^agents-(0|[1-9][0-9]*)-([1-9][0-9]*)$")
_HOST_LIST = re.compile(r"^agents-(0|[1-9][0-9]*)(_(0|[1-9][0-9]*))*$")


def host_ids(name: str) -> tuple[int, ...]:
    """The agent ids of host ``name`` (``host_name``'s inverse); ProtocolError for anything
    else, ``agents`` (a claiming host) included."""
    m = _HOST_RANGE.match(name)
    if m:
        a, b = int(m.group(1)), int(m.group(2))
        if b - a < 2:
            raise ProtocolError(f"host name {name!r}: a range needs two or more agents")
        return tuple(range(a, b))
    if _HOST_LIST.match(name):
        ids = tuple(int(x) for x in name[len(HOST_PREFIX) + 1:].split("_"))
        if list(ids) != sorted(set(ids)) or (len(ids) > 1 and host_name(ids) != name):
            raise ProtocolError(f"host name {name!r}: ids must be distinct and ascending, and a "
                                f"contiguous block is written agents-<a>-<b>")
        return ids
    raise ProtocolError(f"host name {name!r} is not agents-<a>-<b> or agents-<i>[_<j>...]")


def host_key(run: str, host: str, leaf: str) -> str:
    """``vgai/@v1/<run>/host/<host>/<leaf>``: a host's liveliness token or batch key."""
    if leaf not in HOST_LEAVES:
        raise ProtocolError(f"host key leaf {leaf!r}: use one of {HOST_LEAVES}")
    host_ids(host)
    return f"{ROOT}/{check_run(run)}/host/{host}/{leaf}"


def hosts_wildcard(run: str, leaf: str) -> str:
    """``vgai/@v1/<run>/host/*/<leaf>``: every host's ``leaf`` key."""
    if leaf not in HOST_LEAVES:
        raise ProtocolError(f"host key leaf {leaf!r}: use one of {HOST_LEAVES}")
    return f"{ROOT}/{check_run(run)}/host/*/{leaf}"


def parse_host_key(key: str, run: str, leaf: str | None = None) -> tuple[str, str]:
    """(host name, leaf) of ``vgai/@v1/<run>/host/<h>/<leaf>``; ProtocolError otherwise."""
    prefix = f"{ROOT}/{run}/host/"
    parts = key[len(prefix):].split("/") if key.startswith(prefix) else []
    if len(parts) != 2 or parts[1] not in HOST_LEAVES or (leaf is not None and parts[1] != leaf):
        raise ProtocolError(f"key {key!r} is not {prefix}<host>/{leaf or '<leaf>'}")
    host_ids(parts[0])
    return parts[0], parts[1]
