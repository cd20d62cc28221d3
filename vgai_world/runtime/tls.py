"""TLS with mutual authentication for runs that cross machines (``vgai secure init --tls``).

usrpwd (security.py) authenticates a link but leaves it in the clear; on a network you do not
trust, the run's traffic goes over Zenoh's ``tls/`` links instead, and the router's access
control names each process by its certificate's common name (``cert_common_names``) instead
of its username: the same principals and the same rules (``security.access_control``).

Contract. A run has its own CA, made by ``write_tls_secrets`` and named after the run
(``vgai run <run> CA``); it signs one certificate per process and its private key is then
dropped, never written: nobody, the operator included, can mint another certificate for the
run (adding a process means writing the run's files again, which replaces every
certificate). Each certificate's common name is the principal's name (``world``,
``agents-0-4``, ``recorder``, ...; the router's is ``router``), valid ``days`` days from an
hour before it was made (clocks of different machines differ). The router's certificate also
names the addresses clients connect to (``router_hosts``: DNS names or IPs, default
``localhost`` and ``127.0.0.1``): clients check it (``verify_name_on_connect``), so a process
holding another certificate of the run cannot pose as the router. Keys are ECDSA P-256.
Files (directories 0700, files 0600)::

    DIR/router/zenoh.json5     the router's config: tls listener (its cert, key, the run CA),
                               enable_mtls, protocols [tls] only, access_control by
                               cert_common_names, the edge limits (``vgai router --acl``)
    DIR/router/{cert,key,ca}.pem   the router's certificate and key, the run CA's certificate
    DIR/<principal>/credentials    one PEM file: the process's private key, its certificate,
                               the run CA's certificate, in that order (``--credentials``)

A credentials file is self-contained (``apply_client_tls`` hands Zenoh its PEM blocks inline,
``*_base64``), so it works wherever it is mounted. ``read_tls_credentials`` checks it before
anything starts: readable by its owner only, one key that matches its certificate, the
certificate signed by the CA in the file and valid now. The router refuses at the TLS
handshake any client whose certificate this run's CA did not sign (another run's, none):
such a process never joins, so nothing it puts arrives (tests/robust/test_tls.py).

What it protects and what not: docs/RUNTIME.md, "Trust model".
"""

from __future__ import annotations

import base64
import datetime
import ipaddress
import json
import logging
import os
import re
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

from vgai_world.core.config import ConfigError
from vgai_world.runtime import protocol as P
from vgai_world.runtime.edge_limits import MAX_MESSAGE_BYTES, router_limits
from vgai_world.runtime.security import (
    ROUTER_CONFIG,
    Principal,
    RunSecrets,
    _private_dir,
    _private_file,
    access_control,
    read_private,
)

log = logging.getLogger(__name__)

ROUTER = "router"
"""The router certificate's common name (no principal may be called so)."""
DEFAULT_ROUTER_HOSTS = ("localhost", "127.0.0.1")
CERT, KEY, CA = "cert.pem", "key.pem", "ca.pem"
DAYS = 30
"""Default validity of a run's certificates."""
_PEM = re.compile(rb"-----BEGIN ([A-Z ]+)-----\r?\n.*?-----END \1-----\r?\n?", re.S)
_HOSTNAME = re.compile(r"^(?=.{1,253}$)[A-Za-z0-9]([A-Za-z0-9-]{0,61}[A-Za-z0-9])?"
                       r"(\.[A-Za-z0-9]([A-Za-z0-9-]{0,61}[A-Za-z0-9])?)*$")


def _crypto():
    """The ``cryptography`` modules (imported here: only TLS runs need them)."""
    from cryptography import x509
    from cryptography.hazmat.primitives import hashes, serialization
    from cryptography.hazmat.primitives.asymmetric import ec
    from cryptography.x509.oid import ExtendedKeyUsageOID, NameOID

    return x509, hashes, serialization, ec, ExtendedKeyUsageOID, NameOID


def check_router_hosts(hosts: Sequence[str]) -> list[str]:
    """The router's names, each an IP address or a DNS name; ConfigError otherwise."""
    out = []
    for h in hosts:
        h = h.strip().strip("[]")
        try:
            ipaddress.ip_address(h)
        except ValueError:
            if not _HOSTNAME.match(h):
                raise ConfigError(f"--router-host {h!r}: give the router's IP address or DNS "
                                  f"name as clients will connect to it (tls/HOST:PORT)"
                                  ) from None
        out.append(h)
    if not out:
        raise ConfigError("--router-host: give at least one name of the router")
    return list(dict.fromkeys(out))


def _key():
    _, _, _, ec, _, _ = _crypto()
    return ec.generate_private_key(ec.SECP256R1())


def _pem(obj) -> bytes:
    _, _, serialization, _, _, _ = _crypto()
    if hasattr(obj, "private_bytes"):
        return obj.private_bytes(serialization.Encoding.PEM, serialization.PrivateFormat.PKCS8,
                                 serialization.NoEncryption())
    return obj.public_bytes(serialization.Encoding.PEM)


def _usage(x509, ca: bool):
    return x509.KeyUsage(digital_signature=True, key_cert_sign=ca, crl_sign=ca,
                         content_commitment=False, key_encipherment=False,
                         data_encipherment=False, key_agreement=False, encipher_only=False,
                         decipher_only=False)


def make_ca(run: str, days: int = DAYS):
    """(key, certificate) of a new CA for ``run`` (self-signed, may sign end certificates
    only: path length 0)."""
    x509, hashes, _, _, _, NameOID = _crypto()
    key = _key()
    name = x509.Name([x509.NameAttribute(NameOID.COMMON_NAME, f"vgai run {run} CA")])
    now = datetime.datetime.now(datetime.UTC)
    cert = (x509.CertificateBuilder().subject_name(name).issuer_name(name)
            .public_key(key.public_key()).serial_number(x509.random_serial_number())
            .not_valid_before(now - datetime.timedelta(hours=1))
            .not_valid_after(now + datetime.timedelta(days=days))
            .add_extension(x509.BasicConstraints(ca=True, path_length=0), critical=True)
            .add_extension(_usage(x509, ca=True), critical=True)
            .add_extension(x509.SubjectKeyIdentifier.from_public_key(key.public_key()),
                           critical=False)
            .sign(key, hashes.SHA256()))
    return key, cert


def issue(ca_key, ca_cert, name: str, hosts: Sequence[str] = (), days: int = DAYS):
    """(key, certificate) for ``name`` (its common name) signed by the CA, for TLS client and
    server use; ``hosts`` (IPs or DNS names) go into its subject alternative names (the
    router's: what clients verify), else ``name`` itself as a DNS name."""
    x509, hashes, _, _, EKU, NameOID = _crypto()
    key = _key()
    now = datetime.datetime.now(datetime.UTC)
    sans = []
    for h in hosts or [name]:
        try:
            sans.append(x509.IPAddress(ipaddress.ip_address(h)))
        except ValueError:
            sans.append(x509.DNSName(h))
    cert = (x509.CertificateBuilder()
            .subject_name(x509.Name([x509.NameAttribute(NameOID.COMMON_NAME, name)]))
            .issuer_name(ca_cert.subject).public_key(key.public_key())
            .serial_number(x509.random_serial_number())
            .not_valid_before(now - datetime.timedelta(hours=1))
            .not_valid_after(min(now + datetime.timedelta(days=days),
                                 ca_cert.not_valid_after_utc))
            .add_extension(x509.BasicConstraints(ca=False, path_length=None), critical=True)
            .add_extension(_usage(x509, ca=False), critical=True)
            .add_extension(x509.ExtendedKeyUsage([EKU.SERVER_AUTH, EKU.CLIENT_AUTH]),
                           critical=False)
            .add_extension(x509.SubjectAlternativeName(sans), critical=False)
            .add_extension(x509.AuthorityKeyIdentifier.from_issuer_public_key(
                ca_key.public_key()), critical=False)
            .sign(ca_key, hashes.SHA256()))
    return key, cert


def tls_access_control(run: str, principals: Sequence[Principal]) -> dict:
    """``security.access_control``'s rules with every subject named by its certificate's
    common name instead of its username (the same principals, the same rules)."""
    acl = access_control(run, principals)
    acl["subjects"] = [{"id": s["id"], "cert_common_names": list(s["usernames"])}
                       for s in acl["subjects"]]
    return acl


def router_tls_section(router_dir: Path) -> dict:
    """The router's ``transport/link`` TLS settings: listen with its certificate, demand and
    check every client's against the run CA, accept tls/ links only."""
    return {"protocols": ["tls"],
            "tls": {"root_ca_certificate": str(router_dir / CA),
                    "listen_certificate": str(router_dir / CERT),
                    "listen_private_key": str(router_dir / KEY),
                    "enable_mtls": True, "close_link_on_expiration": True}}


def write_tls_secrets(out: Path, run: str, principals: Sequence[Principal],
                      router_hosts: Sequence[str] = DEFAULT_ROUTER_HOSTS,
                      router_path: Path | None = None,
                      owner: tuple[int, int] | None = None,
                      agents_owner: tuple[int, int] | None = None,
                      max_message_size: int | None = None, days: int = DAYS
                      ) -> RunSecrets:
    """Make the run's CA, one certificate per principal and one for the router, and write the
    files of the module docstring under ``out``; a ``security.RunSecrets`` (``users`` None:
    no password dictionary). ``router_path``, ``owner``, ``agents_owner`` (one (uid, gid) for
    every agent host) and ``max_message_size`` as for ``security.write_run_secrets``. Files
    of an earlier call are replaced: its certificates stop working (they are another CA's)."""
    P.check_run(run)
    names = [p.name for p in principals]
    if len(set(names)) != len(names) or ROUTER in names:
        raise ConfigError(f"principals {names}: names must be distinct and not {ROUTER!r}")
    if any(p.role == "ros2" for p in principals):
        raise ConfigError("--tls with --ros2-domain: not supported yet (the ROS 2 side's "
                          "session config uses usrpwd); leave one of them out")
    if not (isinstance(days, int) and days >= 1):
        raise ConfigError(f"--days {days!r}: give a whole number of days, at least 1")
    hosts_list = check_router_hosts(router_hosts)
    if agents_owner is not None and not (len(agents_owner) == 2
                                         and all(isinstance(x, int) for x in agents_owner)):
        raise ConfigError("--tls takes one --agents-owner UID:GID for every agent host")
    out = Path(out)
    ca_key, ca_cert = make_ca(run, days)
    ca_pem = _pem(ca_cert).decode()
    try:
        _private_dir(out)
        if owner is not None or agents_owner is not None:
            os.chmod(out, 0o711)  # handed to other users: each reaches its own directory only
        router = _private_dir(out / "router")
        r_key, r_cert = issue(ca_key, ca_cert, ROUTER, hosts_list, days)
        _private_file(router / KEY, _pem(r_key).decode())
        _private_file(router / CERT, _pem(r_cert).decode())
        _private_file(router / CA, ca_pem)
        seen = Path(router_path) if router_path is not None else router.resolve()
        hosts = [p.agents for p in principals if p.role == "agents" and p.agents is not None]
        limits = router_limits(run, hosts, max_message_size or MAX_MESSAGE_BYTES)
        link = {**limits["transport"]["link"], **router_tls_section(seen)}
        config = {"access_control": tls_access_control(run, principals),
                  "low_pass_filter": limits["low_pass_filter"],
                  "transport": {**limits["transport"], "link": link}}
        _private_file(router / ROUTER_CONFIG, json.dumps(config, indent=1) + "\n")
        creds = {}
        for p in principals:
            d = _private_dir(out / p.name)
            key, cert = issue(ca_key, ca_cert, p.name, (), days)
            creds[p.name] = d / "credentials"
            _private_file(creds[p.name], _pem(key).decode() + _pem(cert).decode() + ca_pem)
            who = (agents_owner or owner) if p.role == "agents" else owner
            if who is not None:
                for path in (d, creds[p.name]):
                    os.chown(path, *who)
    except OSError as e:
        raise ConfigError(f"cannot write the run's certificates under {out} ({e.strerror}); "
                          f"give a writable directory (--owner: run as root)") from None
    del ca_key  # the CA signs nothing more: no certificate of this run can be made later
    log.info("TLS for run %s: CA %r; router names: %s; principals: %s (keys in %s)", run,
             ca_cert.subject.rfc4514_string(), ", ".join(hosts_list), ", ".join(names), out)
    return RunSecrets(out, router / ROUTER_CONFIG, None, creds, None)


@dataclass(frozen=True)
class TlsIdentity:
    """A process's TLS credentials (``read_tls_credentials``)."""

    name: str
    """Its certificate's common name: the principal the router's rules know it by."""
    key_pem: bytes
    cert_pem: bytes
    ca_pem: bytes
    """The run CA's certificate, which the router's certificate must chain to."""


def is_tls_credentials(path: Path) -> bool:
    """Whether ``path`` holds PEM blocks (a TLS credentials file) rather than a usrpwd line;
    False when it cannot be read (``security.read_credentials`` then says why)."""
    try:
        with open(path, "rb") as f:
            return b"-----BEGIN " in f.read(1 << 16)
    except OSError:
        return False


def _load_pems(flag: str, path: Path, text: bytes) -> tuple[list, list]:
    """(private keys, certificates) of the PEM blocks in ``text``."""
    x509, _, serialization, _, _, _ = _crypto()
    keys, certs = [], []
    for m in _PEM.finditer(text):
        kind, block = m.group(1).decode(), m.group(0)
        try:
            if kind == "CERTIFICATE":
                certs.append(x509.load_pem_x509_certificate(block))
            elif kind.endswith("PRIVATE KEY"):
                keys.append(serialization.load_pem_private_key(block, password=None))
        except (ValueError, TypeError) as e:
            raise ConfigError(f"{flag} {path}: a damaged {kind} block ({e}); write the files "
                              f"again with `vgai secure init --tls`") from None
    return keys, certs


def read_tls_credentials(path: Path, flag: str = "--credentials") -> TlsIdentity:
    """The identity in a TLS credentials file (module docstring); ConfigError saying what is
    wrong and how to fix it: unreadable, readable by other users, not one key and a
    certificate plus the CA, a key that is not the certificate's, a certificate that the CA
    in the file did not sign, or one not valid now."""
    _, _, serialization, _, _, NameOID = _crypto()
    path = Path(path)
    redo = "write the files again with `vgai secure init --tls`"
    text = read_private(path, flag, "`vgai secure init --tls`")
    keys, certs = _load_pems(flag, path, text)
    if len(keys) != 1 or len(certs) < 2:
        raise ConfigError(f"{flag} {path}: expected a private key, its certificate and the "
                          f"run CA's certificate (found {len(keys)} key(s), {len(certs)} "
                          f"certificate(s)); {redo}")
    key, cert, ca = keys[0], certs[0], certs[-1]
    pub = serialization.PublicFormat.SubjectPublicKeyInfo
    enc = serialization.Encoding.DER
    if key.public_key().public_bytes(enc, pub) != cert.public_key().public_bytes(enc, pub):
        raise ConfigError(f"{flag} {path}: its private key is not its certificate's; {redo}")
    try:
        cert.verify_directly_issued_by(ca)
    except Exception as e:  # cryptography's InvalidSignature is no ValueError
        raise ConfigError(f"{flag} {path}: its certificate ({cert.issuer.rfc4514_string()}) "
                          f"is not signed by the CA in the file "
                          f"({ca.subject.rfc4514_string()}: {type(e).__name__}); {redo}"
                          ) from None
    now = datetime.datetime.now(datetime.UTC)
    for c, what in ((cert, "its certificate"), (ca, "the run CA's certificate")):
        if not c.not_valid_before_utc <= now <= c.not_valid_after_utc:
            raise ConfigError(f"{flag} {path}: {what} is valid from "
                              f"{c.not_valid_before_utc:%Y-%m-%d %H:%M} to "
                              f"{c.not_valid_after_utc:%Y-%m-%d %H:%M} UTC, not now; {redo}")
    cns = cert.subject.get_attributes_for_oid(NameOID.COMMON_NAME)
    if not cns:
        raise ConfigError(f"{flag} {path}: its certificate has no common name; {redo}")
    return TlsIdentity(str(cns[0].value), _pem(key), _pem(cert), _pem(ca))


def apply_client_tls(conf, ident: TlsIdentity) -> None:
    """Make a Zenoh client config ``conf`` connect over TLS as ``ident``: its key and
    certificate inline (``*_base64``: no paths to resolve where the file is mounted), the run
    CA as the only root, the router's name checked, tls/ links only."""
    def b64(pem: bytes) -> str:
        return json.dumps(base64.b64encode(pem).decode())

    conf.insert_json5("transport/link/protocols", json.dumps(["tls"]))
    conf.insert_json5("transport/link/tls/root_ca_certificate_base64", b64(ident.ca_pem))
    conf.insert_json5("transport/link/tls/connect_private_key_base64", b64(ident.key_pem))
    conf.insert_json5("transport/link/tls/connect_certificate_base64", b64(ident.cert_pem))
    conf.insert_json5("transport/link/tls/enable_mtls", "true")
    conf.insert_json5("transport/link/tls/verify_name_on_connect", "true")


def diagnose(endpoints: Sequence[tuple[str, str, int]], credentials: Path,
             timeout: float = 2.0) -> str | None:
    """Why a TLS client with ``credentials`` cannot join the router at ``endpoints`` (each
    (protocol, host, port), as ``transport.check_endpoint`` gives them), where Zenoh only says
    it timed out: a handshake of our own with the same certificate and CA, which tells a
    refused certificate (another run's) from a router certificate that does not name the host
    connected to or is another CA's. None if a handshake succeeds or none could be
    made (the reason is elsewhere). Called after a failed open only: it costs a connection."""
    import socket
    import ssl

    ident = read_tls_credentials(credentials)
    ctx = ssl.SSLContext(ssl.PROTOCOL_TLS_CLIENT)
    try:
        ctx.load_verify_locations(cadata=ident.ca_pem.decode())
        ctx.load_cert_chain(str(credentials))  # key, certificate (and the CA) in one PEM file
    except (ssl.SSLError, OSError):
        return None  # this Python's OpenSSL cannot use them: no verdict, Zenoh's stands
    for proto, host, port in endpoints:
        ep = f"{proto}/{host}:{port}"
        if proto != "tls":
            continue
        try:
            with socket.create_connection((host, port), timeout=timeout) as raw, \
                    ctx.wrap_socket(raw, server_hostname=host) as s:
                s.settimeout(timeout)
                try:
                    s.recv(1)  # TLS 1.3: the router judges our certificate after the handshake
                except TimeoutError:
                    pass  # accepted: it waits for Zenoh's own handshake
        except ssl.SSLCertVerificationError as e:
            why = e.verify_message or str(e)
            if "mismatch" in why:
                return (f"the router's certificate does not name {host} ({why}); connect by "
                        f"one of its names, or write the files again with `vgai secure init "
                        f"--tls --router-host {host}`")
            return (f"the router at {ep} presents a certificate this run's CA did not sign "
                    f"({why}): another run's router, or --credentials {credentials} is "
                    f"another run's")
        except ssl.SSLError as e:
            return (f"the router at {ep} refused this process's certificate ({e.reason}): "
                    f"its run's CA did not sign it, so --credentials {credentials} is another "
                    f"run's; give this run's")
        except OSError:
            continue
    return None


def router_tls(path: Path) -> dict | None:
    """The TLS section of the router config at ``path`` (``transport/link/tls``), or None if
    it has none (a usrpwd config) or cannot be read (``security.check_router_config`` then
    says why)."""
    try:
        doc = json.loads(Path(path).read_text())
    except (OSError, ValueError):
        return None
    tls = doc.get("transport", {}).get("link", {}).get("tls") if isinstance(doc, dict) else None
    return tls if isinstance(tls, dict) else None


def check_tls_router_config(path: Path) -> None:
    """ConfigError unless the TLS router config at ``path`` enables access control and mTLS,
    and its CA, certificate and key are readable and belong together."""
    x509, _, serialization, _, _, _ = _crypto()
    doc = json.loads(Path(path).read_text())
    tls = router_tls(path) or {}
    acl = doc.get("access_control")
    if not isinstance(acl, dict) or not acl.get("enabled"):
        raise ConfigError(f"--acl {path}: no enabled access_control section")
    if tls.get("enable_mtls") is not True:
        raise ConfigError(f"--acl {path}: TLS without enable_mtls: true would let any client "
                          f"in unnamed; write the files again with `vgai secure init --tls`")
    loaded = {}
    for field in ("root_ca_certificate", "listen_certificate", "listen_private_key"):
        file = tls.get(field)
        try:
            data = Path(file).read_bytes()
        except (OSError, TypeError) as e:
            why = getattr(e, "strerror", None) or "not set"
            raise ConfigError(f"--acl {path}: its {field} {file!r} cannot be read ({why}); "
                              f"write the files again with `vgai secure init --tls` (and "
                              f"--router-path where the router sees them elsewhere)") from None
        try:
            loaded[field] = (serialization.load_pem_private_key(data, password=None)
                             if field.endswith("key") else x509.load_pem_x509_certificate(data))
        except ValueError as e:
            raise ConfigError(f"--acl {path}: its {field} {file} is not PEM ({e})") from None
    try:
        loaded["listen_certificate"].verify_directly_issued_by(loaded["root_ca_certificate"])
    except Exception:  # a signature or issuer mismatch: another run's CA
        raise ConfigError(f"--acl {path}: its certificate is not signed by its CA "
                          f"(root_ca_certificate: another run's?); write the files again with "
                          f"`vgai secure init --tls`") from None


__all__ = ["DEFAULT_ROUTER_HOSTS", "ROUTER", "TlsIdentity", "apply_client_tls",
           "check_router_hosts", "check_tls_router_config", "diagnose", "is_tls_credentials",
           "issue",
           "make_ca", "read_tls_credentials", "router_tls", "router_tls_section",
           "tls_access_control", "write_tls_secrets"]
