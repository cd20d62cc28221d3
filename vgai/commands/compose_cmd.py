"""Write docker-compose.yml for N agents on H agent hosts: one service, user and credential each.

    vgai compose --n 8 --hosts 4 --out docker-compose.yml        # the checked-in file
    vgai compose --n 16 --hosts 4 --out docker-compose.n16.yml
    docker compose -f docker-compose.n16.yml up --build --exit-code-from world

The run's size and its agent hosts are fixed when the file is made, not when it runs: each
agent host is its own service (``agents-0-2`` for agents 0 and 1, as ``vgai swarm --hosts``
splits them), running ``vgai agent --ids`` as its own uid (``--agent-uid`` for the first host,
then one more per host) with its own credentials file, which ``vgai secure init --n N --hosts
H`` writes, owned by that uid, into the ``credentials`` volume. The router lets that user put
and hear only its own agents' keys (docs/RUNTIME.md, "Trust model"), so no agent container can
act for, claim, or stand in for another host's agents: the replicas of one shared ``agents``
identity that compose used to run could do all three (issue 32).

The file is the ``--base`` one (default ./docker-compose.yml) with its two generated blocks
rewritten, ``# >>> vgai compose swarm`` (N, H and the hosts' uids) and ``# >>> vgai compose
agents`` (the agent services); everything else is kept as it is. Rendering the checked-in file
with the defaults gives it back unchanged (tests/recording/test_compose.py checks that it does).
"""

from __future__ import annotations

import argparse
import logging
import re
import sys
from pathlib import Path

from vgai_world.core.config import ConfigError, FlockConfig

log = logging.getLogger(__name__)

DEFAULT_N, DEFAULT_HOSTS, DEFAULT_AGENT_UID = 8, 4, 1001
"""What the checked-in docker-compose.yml is generated with."""
SECRETS = "/run/vgai-secrets"
"""Where every container mounts the credentials volume."""
_BLOCK = re.compile(r"^(?P<indent> *)# >>> vgai compose (?P<tag>\w+)[^\n]*\n.*?"
                    r"^(?P=indent)# <<< vgai compose (?P=tag)\n", re.M | re.S)
_GID = "${VGAI_GID:-1000}"


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--n", type=int, default=DEFAULT_N, help=f"agents (default {DEFAULT_N})")
    p.add_argument("--hosts", type=int, default=DEFAULT_HOSTS, metavar="H",
                   help=f"agent hosts, one service each, with contiguous blocks of the agents "
                        f"(default {DEFAULT_HOSTS}; at most --n)")
    p.add_argument("--agent-uid", type=int, default=DEFAULT_AGENT_UID, metavar="UID",
                   help=f"the first host's uid; host k runs as UID + k (default "
                        f"{DEFAULT_AGENT_UID}); keep them apart from VGAI_UID, the world's")
    p.add_argument("--base", type=Path, default=Path("docker-compose.yml"), metavar="FILE",
                   help="the compose file to rewrite the generated blocks of (default "
                        "./docker-compose.yml, the repository's)")
    p.add_argument("--out", default="-", metavar="FILE",
                   help="where to write it ('-', the default: standard output)")


def host_services(n: int, hosts: int, agent_uid: int) -> list[tuple[str, range, int]]:
    """(service and user name, agent ids, uid) of each agent host: ``vgai swarm``'s blocks.
    ConfigError unless n makes a valid run of the file's defaults (``FlockConfig``), 1 <=
    hosts <= n and the uids are unprivileged."""
    from vgai.commands.swarm_cmd import host_blocks
    from vgai_world.runtime.security import host_user

    try:
        FlockConfig(n=n)  # the world's config: every other field is its default here
    except ConfigError as e:
        raise ConfigError(f"--n {n}: {e}") from None
    if not (isinstance(hosts, int) and 1 <= hosts <= n):
        raise ConfigError(f"--hosts {hosts}: give 1..N (--n {n}) agent hosts")
    if agent_uid < 1:
        raise ConfigError(f"--agent-uid {agent_uid}: give an unprivileged uid, e.g. 1001")
    return [(host_user(ids), ids, agent_uid + k)
            for k, ids in enumerate(host_blocks(n, hosts))]


def _q(text: str) -> str:
    """A YAML double-quoted scalar (the file's style); our values need no escapes."""
    return f'"{text}"'


def swarm_block(n: int, hosts: int, agent_uid: int) -> str:
    """The top-level ``x-swarm`` block: N and H, and the hosts' file owners, as anchors."""
    owners = ",".join(f"{uid}:{_GID}" for _, _, uid in host_services(n, hosts, agent_uid))
    return (f"# >>> vgai compose swarm: `vgai compose --n {n} --hosts {hosts} --agent-uid "
            f"{agent_uid}` writes this block and\n"
            f"# the agent services at the end; edit them with it, not by hand\n"
            f"x-swarm:\n"
            f"  n: &n {_q(str(n))}\n"
            f"  hosts: &hosts {_q(str(hosts))}\n"
            f"  agents-owner: &agents-owner {_q(owners)}\n"
            f"  recorder-config: &recorder-config\n"
            f"    '{{\"n\": {n}, \"steps\": ${{VGAI_STEPS:-100}}, \"seed\": ${{VGAI_SEED:-0}}}}'\n"
            f"# <<< vgai compose swarm\n")


def agents_block(n: int, hosts: int, agent_uid: int) -> str:
    """The agent services, one per host (module docstring), indented under ``services:``."""
    out = []
    for name, ids, uid in host_services(n, hosts, agent_uid):
        span = f"{ids[0]}:{ids[-1] + 1}"
        out.append(
            f"  {name}:  # agents {ids[0]}..{ids[-1]}\n"
            f"    <<: *agent\n"
            f"    user: {_q(f'{uid}:{_GID}')}\n"
            f'    command: ["vgai", "agent", "--run", "${{VGAI_RUN:-compose}}", "--ids", '
            f'{_q(span)},\n'
            f'              "--config", "world", "--connect", "tcp/router:7447",\n'
            f'              "--credentials", "{SECRETS}/{name}/credentials", '
            f'"--connect-timeout", "60",\n'
            f'              "--controller", *controller, "--checkpoint", *checkpoint,\n'
            f'              "--world-timeout", "${{VGAI_START_WAIT:-600}}", '
            f'"--exit-delay", "120"]\n')
    return ("  # >>> vgai compose agents: one service per agent host, each its own uid and "
            "credentials\n" + "\n".join(out) + "  # <<< vgai compose agents\n")


def render(base: str, n: int = DEFAULT_N, hosts: int = DEFAULT_HOSTS,
           agent_uid: int = DEFAULT_AGENT_UID) -> str:
    """``base`` (a compose file's text) with its ``swarm`` and ``agents`` blocks generated for
    ``n`` agents on ``hosts`` hosts; ConfigError if either block is missing."""
    blocks = {"swarm": swarm_block(n, hosts, agent_uid),
              "agents": agents_block(n, hosts, agent_uid)}
    found = {m.group("tag") for m in _BLOCK.finditer(base)}
    if found != set(blocks):
        missing = ", ".join(f"`# >>> vgai compose {t}`" for t in sorted(set(blocks) - found))
        raise ConfigError(f"the compose file lacks its generated block(s) {missing or '?'} "
                          f"(or has others); start from the repository's docker-compose.yml")
    return _BLOCK.sub(lambda m: blocks[m.group("tag")], base)


def run(args: argparse.Namespace) -> int:
    try:
        base = args.base.read_text()
    except OSError as e:
        raise ConfigError(f"--base {args.base}: {e.strerror}; run this in the vgai checkout "
                          f"or give its docker-compose.yml") from None
    text = render(base, args.n, args.hosts, args.agent_uid)
    if args.out == "-":
        sys.stdout.write(text)
        return 0
    try:
        Path(args.out).write_text(text)
    except OSError as e:
        raise ConfigError(f"--out {args.out}: {e.strerror}") from None
    log.info("wrote %s: N = %d on %d agent hosts (`docker compose -f %s up --build "
             "--exit-code-from world`)", args.out, args.n, args.hosts, args.out)
    return 0
