"""Write a run's Zenoh access control and per-process credentials (what ``vgai swarm`` does).

    vgai secure init --run r1 --n 8 --hosts 2 --out secrets/r1       # hosts 0:4 and 4:8
    vgai secure init --run r1 --host 0:4 --host 4:8 --out secrets/r1
    vgai secure init --run compose --n 8 --hosts 4 --out /secrets --router-path /run/vgai \
        --agents-owner 1001:1000,1002:1000,1003:1000,1004:1000 \
        --ready-file /tmp/ready --stay                  # compose's credentials service

Writes (directories 0700, files 0600; vgai_world/runtime/security.py, docs/RUNTIME.md "Trust
model"): DIR/router/zenoh.json5 and DIR/router/users for the router (`vgai router --acl
DIR/router/zenoh.json5`, or `zenohd -c`), and DIR/<user>/credentials for each of the world,
every agent host (``agents-0-4`` for --ids 0:4: its ids are bound to it here, and it may act
for no other) and the observers (recorder, viewer): pass each process only its own file with
``--credentials``. No two hosts share one: ``--claim-ids``, one ``agents`` user for every
replica, is refused (any holder could act for every agent; issue 32). New passwords on every
call; none is printed.

``--stay`` keeps the process up once the files are written, until SIGTERM / SIGINT (then exit
0), with ``--ready-file`` saying when they are: compose's ``credentials`` service must not exit
before the world, since ``docker compose up --exit-code-from world`` stops the whole run as soon
as any container exits, a one-shot service that completed successfully included.
"""

from __future__ import annotations

import argparse
import threading
from pathlib import Path

from vgai_world.core.config import ConfigError
from vgai_world.runtime.processes import catch_stop_signals
from vgai_world.runtime.protocol import ProtocolError, check_run
from vgai_world.runtime.security import OBSERVERS, run_principals, write_run_secrets


def positive_bytes(text: str) -> int:
    """argparse type: a byte count >= 64 KiB (Zenoh's batch size: below it nothing works)."""
    try:
        v = int(float(text))
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r}: give a number of bytes, e.g. 67108864"
                                         ) from None
    if v < 1 << 16:
        raise argparse.ArgumentTypeError(f"{text!r}: use at least 65536 bytes")
    return v


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("action", choices=("init",), help="init: write the run's files")
    p.add_argument("--run", required=True, help="the run id (the world's --run)")
    p.add_argument("--out", type=Path, required=True, metavar="DIR",
                   help="directory to write into (created 0700)")
    hosts = p.add_mutually_exclusive_group(required=True)
    hosts.add_argument("--host", action="append", default=None, metavar="IDS",
                       help="one agent host's ids, START:STOP or a comma list (repeatable)")
    hosts.add_argument("--hosts", type=int, default=None, metavar="H",
                       help="H hosts with contiguous blocks of --n agents (as vgai swarm)")
    # gone (issue 32): kept only to refuse it with the fix, not as argparse's "unrecognized"
    hosts.add_argument("--claim-ids", action="store_true", help=argparse.SUPPRESS)
    p.add_argument("--n", type=int, default=None, help="agents in the run (with --hosts)")
    p.add_argument("--observers", default=",".join(OBSERVERS),
                   help=f"observer users, a comma list of {', '.join(OBSERVERS)} or '' "
                        f"(default both)")
    p.add_argument("--ros2-domain", type=int, default=None, metavar="ID",
                   help="also admit the ROS 2 side (docs/ROS2.md): a 'ros2' user for ROS 2 "
                        "tools and nodes in ROS domain ID, with a Zenoh session config for "
                        "rmw_zenoh_cpp (DIR/ros2/zenoh_session.json5)")
    p.add_argument("--ros2-endpoint", default="tcp/127.0.0.1:7447", metavar="EP",
                   help="the router endpoint that session config connects to (default "
                        "tcp/127.0.0.1:7447)")
    p.add_argument("--router-path", type=Path, default=None, metavar="DIR",
                   help="where the router will see DIR/router (e.g. its container's mount "
                        "point); written into its config as the dictionary's path")
    p.add_argument("--owner", default=None, metavar="UID:GID",
                   help="chown the world's, hosts' and observers' files to UID:GID (a root "
                        "init container handing them to the runtime's user)")
    p.add_argument("--agents-owner", default=None, metavar="UID:GID[,...]",
                   help="chown the agent hosts' files to UID:GID instead (agents running as "
                        "another user then cannot read the world's credentials); a comma list "
                        "gives each host, in order, its own (then none can read another's)")
    p.add_argument("--max-message-size", type=positive_bytes, default=None, metavar="BYTES",
                   help="the largest message the router reassembles, any key (default 64 MiB; "
                        "Zenoh's own is 1 GiB); per-key bounds come from the protocol")
    p.add_argument("--tls", action="store_true",
                   help="TLS with mutual authentication instead of passwords, for runs that "
                        "cross machines (encrypted links): a run CA, one certificate per "
                        "process (DIR/<user>/credentials: key, certificate, CA) and a router "
                        "config that listens on tls/ only and names each client by its "
                        "certificate's common name (vgai_world/runtime/tls.py)")
    p.add_argument("--router-host", action="append", default=None, metavar="HOST",
                   help="with --tls: an address or DNS name clients connect to the router by "
                        "(tls/HOST:PORT), written into its certificate and checked by every "
                        "client (repeatable; default localhost and 127.0.0.1)")
    p.add_argument("--ready-file", type=Path, default=None, metavar="FILE",
                   help="create this file once every file is written (a compose healthcheck "
                        "waits on it); a stale one is removed first, and it goes on exit")
    p.add_argument("--stay", action="store_true",
                   help="once written, stay up until SIGTERM / SIGINT, then exit 0 (compose's "
                        "credentials service: `up --exit-code-from world` ends the run when any "
                        "container exits, a finished one-shot service included)")


def _hosts(args: argparse.Namespace) -> list[list[int]]:
    from vgai.commands.swarm_cmd import host_blocks
    from vgai_agent.node import parse_ids

    if args.claim_ids:
        raise ConfigError("--claim-ids is gone: one 'agents' user shared by every replica let "
                          "any of them act for all agents; give each host its ids with --n N "
                          "--hosts H or --host IDS (compose: `vgai compose`)")
    if args.hosts is not None:
        if args.n is None or args.n < 1 or args.hosts < 1:
            raise ConfigError("--hosts H needs --n N (agents in the run), both at least 1")
        return [list(b) for b in host_blocks(args.n, min(args.hosts, args.n))]
    try:
        return [parse_ids(spec, args.n) for spec in args.host]
    except ValueError as e:
        raise ConfigError(f"--host: {e}") from None


def _owner(spec: str | None, flag: str = "--owner") -> tuple[int, int] | None:
    if spec is None:
        return None
    uid, colon, gid = spec.partition(":")
    if not (uid.isdigit() and colon and gid.isdigit()):
        raise ConfigError(f"{flag} {spec!r}: write it as UID:GID, e.g. 1000:1000")
    return int(uid), int(gid)


def run(args: argparse.Namespace) -> int:
    try:
        check_run(args.run)
    except ProtocolError as e:
        raise ConfigError(f"--run: {e}") from None
    observers = [o for o in args.observers.split(",") if o]
    principals = run_principals(_hosts(args), observers, ros2_domain=args.ros2_domain)
    owners = [_owner(spec, "--agents-owner") for spec in (args.agents_owner or "").split(",")
              if spec]
    agents_owner = owners[0] if len(owners) == 1 else owners or None
    if args.ros2_domain is not None:
        from vgai_world.runtime.transport import check_endpoint

        check_endpoint(args.ros2_endpoint)
    stop = threading.Event()
    if args.stay:
        catch_stop_signals(stop)
    if args.ready_file is not None:  # a container restarted by `up` keeps its /tmp
        args.ready_file.unlink(missing_ok=True)
    if args.router_host is not None and not args.tls:
        raise ConfigError("--router-host names the router in its TLS certificate: add --tls")
    if args.tls:
        from vgai_world.runtime.tls import DEFAULT_ROUTER_HOSTS, write_tls_secrets

        files = write_tls_secrets(args.out, args.run, principals,
                                  router_hosts=args.router_host or DEFAULT_ROUTER_HOSTS,
                                  router_path=args.router_path, owner=_owner(args.owner),
                                  agents_owner=agents_owner,
                                  max_message_size=args.max_message_size)
    else:
        files = write_run_secrets(args.out, args.run, principals,
                                  router_path=args.router_path, owner=_owner(args.owner),
                                  agents_owner=agents_owner,
                                  ros2_endpoint=args.ros2_endpoint,
                                  max_message_size=args.max_message_size)
    listen = " --listen tls/0.0.0.0:7447" if args.tls else ""
    print(f"run {args.run}: router: vgai router --acl {files.router_config}{listen}")
    for p in principals:
        what = f"agents {list(p.agents)}" if p.role == "agents" else p.role
        print(f"  {p.name:<16} {what:<24} --credentials {files.credentials[p.name]}")
    if files.ros2_session is not None:
        print(f"  ROS 2 tools: RMW_IMPLEMENTATION=rmw_zenoh_cpp "
              f"ZENOH_SESSION_CONFIG_URI={files.ros2_session}")
    if args.ready_file is None and not args.stay:
        return 0
    try:
        if args.ready_file is not None:
            try:
                args.ready_file.write_text(f"{args.run}\n")
            except OSError as e:
                raise ConfigError(f"--ready-file {args.ready_file}: {e.strerror}") from None
        if args.stay:
            print("credentials written; staying up until stopped (--stay)", flush=True)
            stop.wait()
    finally:
        if args.ready_file is not None:
            args.ready_file.unlink(missing_ok=True)
    return 0
