"""Issue 32: TLS with mutual authentication (``vgai secure init --tls``, runtime/tls.py): a run
CA and one certificate per process, the router's rules by certificate common name, real
processes over real Zenoh on loopback. The wire itself (encrypted or not) is checked on the
multi-host lab: tests/runtime/test_multihost_tls.py."""

from __future__ import annotations

import json
import re
import stat
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from vgai_world.core.config import ConfigError
from vgai_world.runtime.security import access_control, run_principals
from vgai_world.runtime.tls import (
    TlsIdentity,
    _pem,
    apply_client_tls,
    issue,
    make_ca,
    read_tls_credentials,
    write_tls_secrets,
)
from vgai_world.runtime.transport import Endpoints, free_port, open_session, zenoh_config

ROOT = Path(__file__).resolve().parents[2]
HOSTS = [[0, 1], [2, 3]]


def _mode(p: Path) -> int:
    return stat.S_IMODE(p.stat().st_mode)


def _vgai(*argv: str, timeout: float = 60) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "vgai", *argv], cwd=ROOT,
                          capture_output=True, text=True, timeout=timeout)


def _one_line_error(r: subprocess.CompletedProcess, *needles: str) -> None:
    """Exit 2 with one line on stderr (no traceback) that says each of ``needles``."""
    lines = [ln for ln in r.stderr.splitlines() if ln.strip()]
    assert r.returncode == 2, r.stderr[-2000:]
    assert len(lines) == 1 and "Traceback" not in r.stderr, r.stderr[-2000:]
    for n in needles:
        assert n in lines[0], lines[0]


def test_tls_files_name_each_process_and_keep_no_ca_key(tmp_path):
    from cryptography import x509
    from cryptography.hazmat.primitives import serialization

    principals = run_principals(HOSTS)
    files = write_tls_secrets(tmp_path / "s", "r1", principals,
                              router_hosts=["10.0.0.1", "router.lan"])
    router = files.router_config.parent
    paths = [files.router_config, *(router / f for f in ("cert.pem", "key.pem", "ca.pem")),
             *files.credentials.values()]
    assert all(_mode(p) == 0o600 for p in paths) and _mode(files.root) == 0o700
    assert all(_mode(p.parent) == 0o700 for p in paths)
    ca = x509.load_pem_x509_certificate((router / "ca.pem").read_bytes())
    assert "r1" in ca.subject.rfc4514_string()
    idents = {n: read_tls_credentials(p) for n, p in files.credentials.items()}
    assert {n: i.name for n, i in idents.items()} == {p.name: p.name for p in principals}
    assert all(i.ca_pem == (router / "ca.pem").read_bytes() for i in idents.values())
    # the router's certificate names what clients connect to, and it is the only one that does
    rcert = x509.load_pem_x509_certificate((router / "cert.pem").read_bytes())
    sans = rcert.extensions.get_extension_for_class(x509.SubjectAlternativeName).value
    assert {str(v) for v in sans.get_values_for_type(x509.IPAddress)} == {"10.0.0.1"}
    assert sans.get_values_for_type(x509.DNSName) == ["router.lan"]
    # no file anywhere holds the CA's private key: nothing can sign for this run any more
    ca_pub = ca.public_key().public_bytes(serialization.Encoding.DER,
                                          serialization.PublicFormat.SubjectPublicKeyInfo)
    for f in files.root.rglob("*"):
        if f.is_file() and b"PRIVATE KEY" in f.read_bytes():
            text = f.read_bytes()
            block = text[text.index(b"-----BEGIN PRIVATE KEY"):]
            key = serialization.load_pem_private_key(block[:block.index(b"-----END PRIVATE KEY"
                                                                         b"-----") + 25], None)
            assert key.public_key().public_bytes(
                serialization.Encoding.DER,
                serialization.PublicFormat.SubjectPublicKeyInfo) != ca_pub, f
    # the same rules as with passwords, each subject by its certificate's common name
    doc = json.loads(files.router_config.read_text())
    usrpwd = access_control("r1", principals)
    assert doc["access_control"]["rules"] == usrpwd["rules"]
    assert doc["access_control"]["policies"] == usrpwd["policies"]
    assert doc["access_control"]["subjects"] == [
        {"id": s["id"], "cert_common_names": s["usernames"]} for s in usrpwd["subjects"]]
    link = doc["transport"]["link"]
    assert link["protocols"] == ["tls"] and link["tls"]["enable_mtls"] is True
    assert "auth" not in doc["transport"] and "max_message_size" in link["rx"]
    assert link["tls"]["root_ca_certificate"] == str((router / "ca.pem").resolve())
    again = write_tls_secrets(tmp_path / "s", "r1", principals)
    assert read_tls_credentials(again.credentials["world"]).ca_pem != idents["world"].ca_pem


def test_a_run_over_tls_matches_the_rollout_and_keeps_its_rules(tls_swarm):
    """World and two agent hosts as processes, every link tls/ with its own certificate: the
    trajectory is the in-process rollout's; a host's certificate still may put only its own
    agents' keys (a forged action for another host's agent never reaches the recorder)."""
    from vgai_agent.registry import make_controller
    from vgai_world.core.rollout import rollout

    tls_swarm.prepare("t", HOSTS)
    assert tls_swarm.endpoint.startswith("tls/")
    got: list[str] = []
    tls_swarm.session.declare_subscriber("vgai/@v1/t/agent/*/action",
                                         lambda s: got.append(str(s.key_expr)))
    liar = tls_swarm.client("agents-0-2")
    time.sleep(0.5)  # the recorder's subscriber known to the router
    liar.put("vgai/@v1/t/agent/2/action", b"forged")  # another host's agent: refused
    liar.put("vgai/@v1/t/agent/0/action", b"own")  # its own (no world yet: harmless)
    t_end = time.monotonic() + 10
    while not got and time.monotonic() < t_end:
        time.sleep(0.05)
    time.sleep(0.3)
    assert got == ["vgai/@v1/t/agent/0/action"]
    liar.close()
    h = tls_swarm.start(run="t", n=4, steps=15, hosts=HOSTS)
    res = h.wait(timeout=120)
    ref = rollout(h.cfg, make_controller("local", h.cfg), seed=0)
    np.testing.assert_allclose(res.traj.positions, ref.positions, rtol=0, atol=1e-12)
    c = res.counters
    assert c["received_action"] == 4 * 15 and c["late"] == c["duplicate"] == 0, c


def test_a_certificate_from_another_run_is_refused(tls_swarm, tmp_path):
    """The router admits only certificates of its run's CA: a process holding another run's
    (even one that trusts this run's CA, so that it would accept the router) never joins, so
    nothing it puts arrives; a router address its certificate does not name is refused by the
    client; the command says so in one line."""
    import zenoh

    tls_swarm.prepare("t", HOSTS)
    ep = tls_swarm.endpoint
    other = write_tls_secrets(tmp_path / "other", "elsewhere", run_principals(HOSTS))
    mine = read_tls_credentials(tls_swarm.secrets.credentials["world"])
    theirs = read_tls_credentials(other.credentials["world"])
    got: list[bytes] = []
    tls_swarm.session.declare_subscriber("vgai/@v1/t/**", lambda s: got.append(b"x"))
    # another run's world certificate, this run's CA to verify the router: the router refuses
    crafted = TlsIdentity("world", theirs.key_pem, theirs.cert_pem, mine.ca_pem)
    conf = zenoh_config(Endpoints(mode="client", connect=[ep], connect_timeout=3.0,
                                  credentials=tls_swarm.secrets.credentials["world"]))
    apply_client_tls(conf, crafted)
    with pytest.raises(zenoh.ZError, match="Unable to connect"):
        zenoh.open(conf)
    assert got == []
    # the same with our client: another run's credentials file (its CA does not know this
    # router either), one line that says so
    with pytest.raises(ConnectionError, match="presents a certificate this run's CA did not"):
        open_session(Endpoints(mode="client", connect=[ep], connect_timeout=3.0,
                               credentials=other.credentials["world"]))
    r = _vgai("agent", "--run", "t", "--ids", "0,1", "--connect", ep, "--credentials",
              str(other.credentials["agents-0-2"]), "--controller", "local",
              "--connect-timeout", "3", timeout=120)
    _one_line_error(r, "cannot reach a Zenoh router", "another run's")
    # this run's credentials connect (the control) ...
    open_session(Endpoints(mode="client", connect=[ep], connect_timeout=10.0,
                           credentials=tls_swarm.secrets.credentials["viewer"])).close()
    # ... but not to a name the router's certificate does not carry (127.0.0.2 is loopback
    # too, but not in the certificate's names: a process of the run posing as the router
    # under another address would be refused the same way)
    port = free_port()
    with open_session(Endpoints(mode="router", listen=[f"tls/127.0.0.2:{port}"],
                                acl=tls_swarm.secrets.router_config)):
        with pytest.raises(ConnectionError, match="certificate does not name 127.0.0.2"):
            open_session(Endpoints(mode="client", connect=[f"tls/127.0.0.2:{port}"],
                                   connect_timeout=3.0,
                                   credentials=tls_swarm.secrets.credentials["viewer"]))
    # a router that trusts another CA for its clients refuses ours, and the client says why
    conf = zenoh.Config.from_file(str(tls_swarm.secrets.router_config))
    conf.insert_json5("transport/link/tls/root_ca_certificate",
                      json.dumps(str(other.router_config.parent / "ca.pem")))
    conf.insert_json5("scouting/multicast/enabled", "false")
    conf.insert_json5("listen/endpoints", json.dumps([f"tls/127.0.0.1:{port}"]))
    with zenoh.open(conf):
        with pytest.raises(ConnectionError, match="refused this process's certificate"):
            open_session(Endpoints(mode="client", connect=[f"tls/127.0.0.1:{port}"],
                                   connect_timeout=3.0,
                                   credentials=tls_swarm.secrets.credentials["viewer"]))


def _blocks(path: Path) -> list[str]:
    """The PEM blocks of a credentials file: key, certificate, CA."""
    return re.findall(r"-----BEGIN [A-Z ]+-----\n.*?-----END [A-Z ]+-----\n", path.read_text(),
                      re.S)


def test_bad_tls_input_is_one_line_before_anything_starts(tmp_path):
    files = write_tls_secrets(tmp_path / "s", "r1", run_principals(HOSTS))
    other = write_tls_secrets(tmp_path / "o", "r2", run_principals(HOSTS))
    world = files.credentials["world"]
    key, cert, ca = _blocks(world)

    def bad(name: str, text: str, mode: int = 0o600) -> Path:
        f = tmp_path / name
        f.write_text(text)
        f.chmod(mode)
        return f

    with pytest.raises(ConfigError, match="cannot read it"):
        read_tls_credentials(tmp_path / "missing.pem")
    with pytest.raises(ConfigError, match="chmod 600"):
        read_tls_credentials(bad("open.pem", world.read_text(), 0o644))
    with pytest.raises(ConfigError, match="expected a private key, its certificate and"):
        read_tls_credentials(bad("nokey.pem", cert + ca))
    lines = cert.splitlines(keepends=True)
    lines[3] = lines[3][:10] + ("A" if lines[3][10] != "A" else "B") + lines[3][11:]
    with pytest.raises(ConfigError, match="damaged|not signed"):
        read_tls_credentials(bad("damaged.pem", key + "".join(lines) + ca))
    # this run's key and certificate with another run's CA: wrong CA
    with pytest.raises(ConfigError, match="not signed by the CA in the file"):
        read_tls_credentials(bad("wrongca.pem", key + cert + _blocks(other.credentials[
            "world"])[2]))
    # another process's key with this one's certificate
    with pytest.raises(ConfigError, match="private key is not its certificate's"):
        read_tls_credentials(bad("mixed.pem", _blocks(files.credentials["viewer"])[0]
                                 + cert + ca))
    # a certificate past its end (made by hand: the run's CA key is gone, so from a new CA)
    ca_key, ca_cert = make_ca("r1")
    old_key, old_cert = issue(ca_key, ca_cert, "world", days=1)
    x509_old = _expired(ca_key, old_cert)
    with pytest.raises(ConfigError, match="not now"):
        read_tls_credentials(bad("expired.pem", (_pem(old_key) + _pem(x509_old)
                                                  + _pem(ca_cert)).decode()))
    # through the commands: one line, exit 2, before any session opens
    port = free_port()
    r = _vgai("agent", "--run", "r1", "--ids", "0,1", "--connect", f"tls/127.0.0.1:{port}",
              "--credentials", str(tmp_path / "wrongca.pem"), "--controller", "local")
    _one_line_error(r, "not signed by the CA in the file")
    r = _vgai("agent", "--run", "r1", "--ids", "0,1", "--connect", f"tls/127.0.0.1:{port}",
              "--credentials", str(tmp_path / "missing.pem"), "--controller", "local")
    _one_line_error(r, "missing.pem", "cannot read it")
    r = _vgai("agent", "--run", "r1", "--ids", "0,1", "--connect", f"tcp/127.0.0.1:{port}",
              "--credentials", str(world), "--controller", "local")
    _one_line_error(r, "connect to tls/HOST:PORT endpoints only")
    r = _vgai("agent", "--run", "r1", "--ids", "0,1", "--connect", f"tls/127.0.0.1:{port}",
              "--controller", "local")
    _one_line_error(r, "needs --credentials from `vgai secure init --tls`")
    r = _vgai("router", "--acl", str(files.router_config), "--listen",
              f"tcp/127.0.0.1:{port}")
    _one_line_error(r, "is a TLS config", "tls/HOST:PORT")
    (files.router_config.parent / "key.pem").unlink()
    r = _vgai("router", "--acl", str(files.router_config), "--listen",
              f"tls/127.0.0.1:{port}")
    _one_line_error(r, "listen_private_key", "cannot be read")
    cfg = json.loads(files.router_config.read_text())
    cfg["transport"]["link"]["tls"]["root_ca_certificate"] = str(
        other.router_config.parent / "ca.pem")
    cfg["transport"]["link"]["tls"]["listen_private_key"] = str(
        other.router_config.parent / "key.pem")
    files.router_config.write_text(json.dumps(cfg))
    r = _vgai("router", "--acl", str(files.router_config), "--listen",
              f"tls/127.0.0.1:{port}")
    _one_line_error(r, "not signed by its CA")
    r = _vgai("secure", "init", "--run", "r1", "--n", "4", "--hosts", "2", "--out",
              str(tmp_path / "x"), "--router-host", "10.0.0.1")
    _one_line_error(r, "add --tls")
    r = _vgai("secure", "init", "--run", "r1", "--n", "4", "--hosts", "2", "--out",
              str(tmp_path / "x"), "--tls", "--router-host", "not a host!")
    _one_line_error(r, "--router-host 'not a host!'")
    r = _vgai("secure", "init", "--run", "r1", "--n", "4", "--hosts", "2", "--out",
              str(tmp_path / "x"), "--tls", "--ros2-domain", "3")
    _one_line_error(r, "--tls with --ros2-domain: not supported yet")
    assert not (tmp_path / "x").exists()


def _expired(ca_key, cert):
    """``cert`` re-signed by ``ca_key`` with a validity that ended yesterday."""
    import datetime

    from cryptography import x509
    from cryptography.hazmat.primitives import hashes

    now = datetime.datetime.now(datetime.UTC)
    b = (x509.CertificateBuilder().subject_name(cert.subject).issuer_name(cert.issuer)
         .public_key(cert.public_key()).serial_number(x509.random_serial_number())
         .not_valid_before(now - datetime.timedelta(days=3))
         .not_valid_after(now - datetime.timedelta(days=1)))
    for ext in cert.extensions:
        b = b.add_extension(ext.value, critical=ext.critical)
    return b.sign(ca_key, hashes.SHA256())


def test_secure_init_tls_prints_paths_never_keys(tmp_path):
    r = _vgai("secure", "init", "--tls", "--run", "r1", "--n", "4", "--hosts", "2", "--out",
              str(tmp_path / "s"), "--router-host", "10.0.0.1")
    assert r.returncode == 0, r.stderr
    assert "--listen tls/0.0.0.0:7447" in r.stdout and "agents-2-4" in r.stdout
    assert "PRIVATE KEY" not in r.stdout + r.stderr
    for name in ("world", "agents-0-2", "agents-2-4", "recorder", "viewer"):
        assert read_tls_credentials(tmp_path / "s" / name / "credentials").name == name
