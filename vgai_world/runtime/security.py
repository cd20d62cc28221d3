"""Per-run Zenoh access control and credentials: who may put and subscribe on which keys.

Contract (docs/RUNTIME.md, "Trust model"). A run has these principals, one Zenoh username each:

- ``world``: the world process; every key of the run, both ways.
- an agent host, user ``agents-<a>-<b>`` for agents a..b-1 (``agents-1_5_7`` for a list):
  *puts* only its agents' ``action`` and ``outbox``, declares only their ``alive`` tokens;
  *subscribes* only to its agents' ``obs`` and ``inbox`` and to ``world/end``; the same on its
  own batch keys, ``host/<user>/{action,outbox}`` (put), ``host/<user>/{obs,inbox}``
  (subscribe) and ``host/<user>/alive`` (token); watches ``world/alive`` and asks who of
  ``agent/*/alive`` is up; queries ``world/config`` only (never ``world/ids``: a host's ids are
  fixed when its credentials are made, not claimed). The router also forwards it nothing but
  those keys. No two hosts share a user, and no user may act for every agent: a shared one let
  any holder forge every other agent's actions, claim every id and squat every agent's token
  (issue 32).
- an observer, ``recorder`` or ``viewer``: subscribes to every key of the run, queries
  ``world/config``, watches ``world/alive``, declares only its own ``<name>/alive`` token (the
  world waits for ``recorder/alive``) and puts nothing.
- with ROS 2 on (``ros2_domain``; docs/ROS2.md), ``ros2``: the ROS 2 tools and nodes of the
  run (rmw_zenoh_cpp, with the Zenoh session config ``ros2/zenoh_session.json5``). In the ROS
  domain d it subscribes to every topic (``d/**``), *puts* only drone commands
  (``d/vgai/*/cmd/**``: only drones flown by a ``--controller ros2`` host listen), may
  run its nodes' own services (queryables, queries and replies on ``d/**``) and takes part in
  the ROS graph (``@ros2_lv/d/**``: tokens, watching, asking). It never reaches a key of the
  run. The world may also use ``d/vgai/**``, ``d/tf/**`` and ``@ros2_lv/d/**`` (its ROS
  topics); a host given its ids may subscribe to its drones' command keys and declare ROS graph
  tokens.

Everything else, keys of other runs included, is denied (``default_permission: deny``). Every
principal may learn which subscribers, queryables and tokens exist in the run (egress
declarations on the run's keys): Zenoh needs them to route, and they carry no data.

The router enforces it: ``transport.auth.usrpwd.dictionary_file`` (``user:password`` lines)
authenticates each client at connect, and ``access_control`` applies the rules per username on
the messages a client sends (ingress) and the router forwards to it (egress). Files written by
``write_run_secrets`` (directories 0700, files 0600; ``vgai secure init``)::

    DIR/router/zenoh.json5          the router's config: access_control + usrpwd dictionary
                                    path (``vgai router --acl``, or ``zenohd -c``)
    DIR/router/users                the dictionary: every principal's password (router only)
    DIR/<principal>/credentials     one ``user:password`` line (``--credentials``)

Passwords are 32 random URL-safe characters (``secrets.token_urlsafe``), new for every call,
never logged. usrpwd authenticates a link (a challenge-response over the nonce: the password
never crosses the wire) but does not encrypt it: for runs that cross machines,
``vgai_world.runtime.tls`` (``vgai secure init --tls``) gives the same principals and rules
over TLS with mutual authentication, each named by its certificate's common name.
"""

from __future__ import annotations

import json
import logging
import os
import secrets
import stat
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path

from vgai_world.core.config import ConfigError
from vgai_world.runtime import protocol as P

log = logging.getLogger(__name__)

ROS2 = "ros2"
"""The ROS 2 side's principal (``run_principals(..., ros2_domain=...)``)."""
OBSERVERS = ("recorder", "viewer")
"""Observer principals and their liveliness token's leaf (``<run>/<name>/alive``)."""
ROUTER_CONFIG = "zenoh.json5"
ROS2_SESSION = "zenoh_session.json5"
"""The ROS 2 principal's Zenoh session config, beside its credentials."""
USERS = "users"
CREDENTIALS = "credentials"
_ALL = ["put", "delete", "declare_subscriber", "query", "reply", "declare_queryable",
        "liveliness_token", "liveliness_query", "declare_liveliness_subscriber"]
_DECLARATIONS = ["declare_subscriber", "declare_queryable", "liveliness_token"]


@dataclass(frozen=True)
class Principal:
    """One Zenoh user of a run."""

    name: str
    """The username (also the name of its directory)."""
    role: str
    """'world', 'agents' or 'observer'."""
    agents: tuple[int, ...] | None = None
    """Agents an 'agents' principal acts for (an 'agents' principal without them is refused:
    ``access_control``)."""
    domain: int | None = None
    """The ROS domain of the 'ros2' principal."""


def host_user(ids: Sequence[int]) -> str:
    """The username of the host of ``ids``: ``agents-0-4`` for 0..3, ``agents-1_5_7``; the
    same as its ``protocol.host_name``, so the rules can name its batch keys
    ``host/<user>/...``."""
    if ids is None:  # protocol.host_name(None) is the claiming replicas' name, no user's
        raise ConfigError("an agent host's user needs its ids")
    return P.host_name(ids)


def run_principals(hosts: Iterable[Sequence[int]],
                   observers: Iterable[str] = OBSERVERS,
                   ros2_domain: int | None = None) -> list[Principal]:
    """The world, one principal per agent host (``hosts``: the ids of each, bound to it here,
    for good), the ``observers`` and, with a ``ros2_domain``, the ``ros2`` principal of the
    ROS 2 side. ConfigError for hosts None (a principal shared by hosts that claim their ids:
    gone, issue 32), a host without ids or an id in two hosts."""
    if hosts is None:
        raise ConfigError("agent hosts that claim their ids would share one user that may act "
                          "for every agent; give each host its ids (--n N --hosts H, --host)")
    out = [Principal("world", "world")]
    seen: set[int] = set()
    for ids in hosts:
        ids = tuple(sorted(int(i) for i in ids))
        if not ids or seen & set(ids):
            raise ConfigError(f"agent hosts {list(hosts)}: each needs ids, and no id may be "
                              f"in two hosts")
        seen |= set(ids)
        out.append(Principal(host_user(ids), "agents", ids))
    for name in observers:
        if name not in OBSERVERS:
            raise ConfigError(f"observer {name!r}: use one of {OBSERVERS}")
        out.append(Principal(name, "observer"))
    if ros2_domain is not None:
        from vgai_world.runtime.ros2 import check_domain

        try:
            out.append(Principal(ROS2, "ros2", domain=check_domain(ros2_domain)))
        except ValueError as e:
            raise ConfigError(str(e)) from None
    return out


def _rule(rid: str, messages: list[str], flow: str, keys: list[str]) -> dict:
    return {"id": rid, "messages": messages, "flows": [flow], "permission": "allow",
            "key_exprs": keys}


def access_control(run: str, principals: Sequence[Principal]) -> dict:
    """Zenoh's ``access_control`` section for ``run``: the rules of the module docstring."""
    root = P.run_root(run)
    every = f"{root}/**"
    domains = [p.domain for p in principals if p.role == "ros2"]
    d = domains[0] if domains else None
    ros_world = [] if d is None else [f"{d}/vgai/**", f"{d}/tf/**", f"@ros2_lv/{d}/**"]
    ros_space = [] if d is None else [f"{d}/**", f"@ros2_lv/{d}/**"]
    rules = [_rule("world", _ALL, "ingress", [every, *ros_world]),
             _rule("world-out", _ALL, "egress", [every, *ros_world]),
             _rule("declarations-out", _DECLARATIONS, "egress", [every, *ros_space])]
    policies = [{"id": "world", "rules": ["world", "world-out"], "subjects": ["world"]}]
    subjects = [{"id": p.name, "usernames": [p.name]} for p in principals]
    for p in principals:
        if p.role == "world":
            continue
        mine: list[tuple[str, list[str], str, list[str]]]
        if p.role == "agents":
            if not p.agents:  # never a wildcard: that user could act for every agent
                raise ConfigError(f"principal {p.name!r}: an agent host needs its ids")
            ids = [str(i) for i in p.agents]
            hkeys = [f"{root}/host/{p.name}"]  # its batch keys (protocol.host_key)

            def agent(*leaves: str, host: list[str], ids: list[str] = ids,
                      hkeys: list[str] = hkeys) -> list[str]:
                """The agents' ``leaves`` keys, and the host keys ``host`` that carry them."""
                return ([f"{root}/agent/{i}/{leaf}" for leaf in leaves for i in ids]
                        + [f"{h}/{leaf}" for h in hkeys for leaf in host])

            queries = [P.world_key(run, "config")]  # not world/ids: its ids are its user's
            mine = [
                ("put", ["put"], "ingress", agent("action", "outbox", host=["reply"])),
                ("sub", ["declare_subscriber"], "ingress",
                 agent("obs", "inbox", host=["obs", "inbox"]) + [P.world_key(run, "end")]),
                ("token", ["liveliness_token"], "ingress", agent("alive", host=["alive"])),
                ("watch", ["declare_liveliness_subscriber"], "ingress",
                 [P.world_key(run, "alive")]),
                ("who", ["liveliness_query"], "ingress", [P.agents_wildcard(run, "alive")]),
                ("query", ["query"], "ingress", queries),
                ("get", ["put"], "egress",
                 agent("obs", "inbox", host=["obs", "inbox"]) + [P.world_key(run, "end")]),
                ("replies", ["reply"], "egress", queries),
            ]
            if d is not None:  # its drones flown from ROS 2
                cmds = [f"{d}/vgai/drone_{i}/cmd/**" for i in p.agents]
                mine += [("ros2-sub", ["declare_subscriber"], "ingress", cmds),
                         ("ros2-get", ["put"], "egress", cmds),
                         ("ros2-token", ["liveliness_token"], "ingress", [f"@ros2_lv/{d}/**"])]
        elif p.role == "observer":
            mine = [
                ("sub", ["declare_subscriber"], "ingress", [every]),
                ("token", ["liveliness_token"], "ingress", [f"{root}/{p.name}/alive"]),
                ("watch", ["declare_liveliness_subscriber"], "ingress",
                 [P.world_key(run, "alive")]),
                ("query", ["query"], "ingress", [P.world_key(run, "config")]),
                ("get", ["put"], "egress", [every]),
                ("replies", ["reply"], "egress", [P.world_key(run, "config")]),
            ]
        elif p.role == "ros2":
            graph, space = f"@ros2_lv/{d}/**", f"{d}/**"
            mine = [
                ("sub", ["declare_subscriber"], "ingress", [space]),
                ("get", ["put"], "egress", [f"{d}/vgai/**", f"{d}/tf/**"]),
                ("cmd", ["put"], "ingress", [f"{d}/vgai/*/cmd/**"]),
                ("services", ["declare_queryable", "query", "reply"], "ingress", [space]),
                ("services-out", ["query", "reply"], "egress", [space]),
                ("graph", ["liveliness_token", "declare_liveliness_subscriber",
                           "liveliness_query"], "ingress", [graph]),
                ("graph-out", ["reply"], "egress", [graph]),
            ]
        else:
            raise ConfigError(f"principal {p.name!r}: unknown role {p.role!r}")
        names = []
        for what, messages, flow, keys in mine:
            rid = f"{p.name}-{what}"
            rules.append(_rule(rid, messages, flow, keys))
            names.append(rid)
        policies.append({"id": p.name, "rules": [*names, "declarations-out"],
                         "subjects": [p.name]})
    return {"enabled": True, "default_permission": "deny", "rules": rules,
            "subjects": subjects, "policies": policies}


@dataclass(frozen=True)
class RunSecrets:
    """Where ``write_run_secrets`` put a run's files."""

    root: Path
    router_config: Path
    """The router's config (``vgai router --acl``; ``zenohd -c``)."""
    users: Path | None
    """The router's password dictionary; None for TLS (``tls.write_tls_secrets``)."""
    credentials: dict[str, Path]
    """Principal name -> its credentials file (``--credentials``)."""
    ros2_session: Path | None = None
    """With a ``ros2`` principal: the Zenoh session config that ROS 2 tools use
    (``ZENOH_SESSION_CONFIG_URI``): client mode, the router's endpoint, its credentials."""

    def host(self, ids: Sequence[int]) -> Path:
        """The credentials file of the host of ``ids``."""
        return self.credentials[host_user(ids)]


def _private_dir(path: Path) -> Path:
    path.mkdir(mode=0o700, parents=True, exist_ok=True)
    os.chmod(path, 0o700)  # an existing directory too: mkdir's mode only applies to new ones
    return path


def _private_file(path: Path, text: str) -> None:
    """Write ``text`` to ``path`` readable by its owner only, from the first byte on."""
    tmp = path.with_name(path.name + ".tmp")
    tmp.unlink(missing_ok=True)
    fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o600)
    with os.fdopen(fd, "w") as f:
        f.write(text)
    os.replace(tmp, path)


def write_run_secrets(out: Path, run: str, principals: Sequence[Principal],
                      router_path: Path | None = None,
                      owner: tuple[int, int] | None = None,
                      agents_owner: tuple[int, int] | Sequence[tuple[int, int]] | None = None,
                      ros2_endpoint: str = "tcp/127.0.0.1:7447",
                      max_message_size: int | None = None) -> RunSecrets:
    """Generate every principal's password and write the run's files under ``out`` (module
    docstring). ``router_path``: where the router will find its directory (e.g. a container's
    mount point; default ``out/router``), written into its config as the dictionary's path.
    ``owner`` (uid, gid): chown every principal's directory and file but the router's (a root
    init container handing files to the runtime's user); ``agents_owner``: the agent hosts'
    instead (default ``owner``), so that agents running as another user cannot read the
    world's or the observers' credentials: one (uid, gid) for every host, or a list of one per
    agent host in the order of ``principals``, so that no host can read another's either
    (compose: one uid per agent service). Files of an earlier call are replaced: old
    passwords stop working. With a ``ros2`` principal, ``ros2/zenoh_session.json5`` connects
    ROS 2 tools to ``ros2_endpoint`` with its credentials. The router's config also bounds
    message sizes at its edge (``edge_limits``: per key, and ``max_message_size`` bytes, default
    ``edge_limits.MAX_MESSAGE_BYTES``, for any message)."""
    from vgai_world.runtime.edge_limits import MAX_MESSAGE_BYTES, router_limits

    P.check_run(run)
    names = [p.name for p in principals]
    if len(set(names)) != len(names) or "router" in names:
        raise ConfigError(f"principals {names}: names must be distinct and not 'router'")
    hosts_of = [p.name for p in principals if p.role == "agents"]
    owners = _host_owners(hosts_of, agents_owner or owner)
    out = Path(out)
    try:
        _private_dir(out)
        if owner is not None or agents_owner is not None:
            # handed to other users: each must reach its own 0700 directory, list none
            os.chmod(out, 0o711)
        router = _private_dir(out / "router")
        passwords = {p.name: secrets.token_urlsafe(24) for p in principals}
        _private_file(router / USERS, "".join(f"{u}:{pw}\n" for u, pw in passwords.items()))
        users_seen = (Path(router_path) if router_path is not None else router.resolve()) / USERS
        hosts = [p.agents for p in principals if p.role == "agents" and p.agents is not None]
        limits = router_limits(run, hosts, max_message_size or MAX_MESSAGE_BYTES)
        config = {"access_control": access_control(run, principals),
                  "low_pass_filter": limits["low_pass_filter"],
                  "transport": {"auth": {"usrpwd": {"dictionary_file": str(users_seen)}},
                                **limits["transport"]}}
        _private_file(router / ROUTER_CONFIG, json.dumps(config, indent=1) + "\n")
        creds = {}
        ros2_session = None
        roles = {p.name: p.role for p in principals}
        for name, pw in passwords.items():
            d = _private_dir(out / name)
            creds[name] = d / CREDENTIALS
            _private_file(creds[name], f"{name}:{pw}\n")
            files = [d, creds[name]]
            if roles[name] == "ros2":
                ros2_session = d / ROS2_SESSION
                _private_file(ros2_session, json.dumps({
                    "mode": "client", "connect": {"endpoints": [ros2_endpoint]},
                    "scouting": {"multicast": {"enabled": False}},
                    "transport": {"auth": {"usrpwd": {"user": name, "password": pw}}}},
                    indent=1) + "\n")
                files.append(ros2_session)
            who = owners[name] if roles[name] == "agents" else owner
            if who is not None:
                for path in files:
                    os.chown(path, *who)
    except OSError as e:
        raise ConfigError(f"cannot write the run's credentials under {out} ({e.strerror}); "
                          f"give a writable directory (--owner: run as root)") from None
    log.info("access control for run %s: %s (passwords in %s)", run, ", ".join(names), out)
    return RunSecrets(out, router / ROUTER_CONFIG, router / USERS, creds,
                      ros2_session if ROS2 in roles.values() else None)


def _host_owners(hosts: Sequence[str], spec: tuple[int, int] | Sequence[tuple[int, int]] | None
                 ) -> dict[str, tuple[int, int] | None]:
    """Agent host name -> (uid, gid) of its files: ``spec`` one pair for all, or one per host."""
    if spec is None or (len(spec) == 2 and all(isinstance(x, int) for x in spec)):
        return dict.fromkeys(hosts, spec)  # type: ignore[arg-type]
    pairs = [tuple(p) for p in spec]  # type: ignore[union-attr]
    if len(pairs) != len(hosts):
        raise ConfigError(f"{len(pairs)} agent owners for {len(hosts)} agent hosts "
                          f"({', '.join(hosts)}): give one UID:GID for all or one per host")
    return dict(zip(hosts, pairs, strict=True))  # type: ignore[arg-type]


def read_private(path: Path, flag: str = "--credentials",
                 maker: str = "`vgai secure init`") -> bytes:
    """The bytes of a secret file that must be readable by its owner only; ConfigError saying
    how to fix it (``flag`` names the option, ``maker`` the command that writes the file)."""
    try:
        st = path.stat()
        data = path.read_bytes()
    except OSError as e:
        raise ConfigError(f"{flag} {path}: cannot read it ({e.strerror}); give the file "
                          f"{maker} wrote for this process") from None
    if st.st_mode & (stat.S_IRWXG | stat.S_IRWXO):
        raise ConfigError(f"{flag} {path}: readable by other users (mode "
                          f"{stat.S_IMODE(st.st_mode):04o}); run chmod 600 {path}")
    return data


def read_credentials(path: Path) -> tuple[str, str]:
    """(user, password) of a credentials file: one ``user:password`` line, readable by its
    owner only; ConfigError saying how to fix it otherwise."""
    path = Path(path)
    text = read_private(path).decode(errors="replace")
    lines = [ln.strip() for ln in text.splitlines() if ln.strip()]
    user, colon, password = lines[0].partition(":") if len(lines) == 1 else ("", "", "")
    if not colon or not user.strip() or not password.strip():
        raise ConfigError(f"--credentials {path}: expected one line USER:PASSWORD (the file "
                          f"`vgai secure init` writes)")
    return user.strip(), password.strip()


def check_router_config(path: Path) -> Path:
    """ConfigError unless ``path`` is a readable JSON router config whose access control is
    enabled and whose usrpwd dictionary exists; returns the dictionary's path."""
    try:
        doc = json.loads(Path(path).read_text())
    except OSError as e:
        raise ConfigError(f"--acl {path}: cannot read it ({e.strerror}); give the "
                          f"router/{ROUTER_CONFIG} that `vgai secure init` wrote") from None
    except ValueError as e:
        raise ConfigError(f"--acl {path}: not JSON ({e})") from None
    acl = doc.get("access_control") if isinstance(doc, dict) else None
    users = (doc.get("transport", {}).get("auth", {}).get("usrpwd", {})
             .get("dictionary_file") if isinstance(doc, dict) else None)
    if not isinstance(acl, dict) or not acl.get("enabled"):
        raise ConfigError(f"--acl {path}: no enabled access_control section")
    if not users or not Path(users).is_file():
        raise ConfigError(f"--acl {path}: its user dictionary {users!r} is missing; write the "
                          f"files again with `vgai secure init`")
    return Path(users)


__all__ = ["OBSERVERS", "ROS2", "ROS2_SESSION", "Principal", "RunSecrets", "access_control",
           "check_router_config",
           "host_user", "read_credentials", "read_private", "run_principals", "write_run_secrets"]
