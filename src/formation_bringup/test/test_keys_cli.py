"""``formation keys create`` (formation_ros.keys, formation_bringup.sros2): the keystore a run
flies with and the SROS2 keystore for full installs, checked with independent tools — the
``cryptography`` certificate chain and ``openssl smime -verify`` for the signed documents."""

from __future__ import annotations

import re
import shutil
import stat
import subprocess
from pathlib import Path

import pytest
from cryptography import x509
from formation_bringup.cli import main
from formation_bringup.sros2 import OBSERVERS
from formation_ros.keys import load_roster, swarm_members


def test_keys_create_writes_roster_and_0600_keys_and_refuses_misuse(tmp_path: Path, capsys) -> None:
    assert main(["keys", "create", str(tmp_path / "ks"), "--agents", "3"]) == 0
    roster = load_roster(tmp_path / "ks")
    assert set(roster.members) == {
        "affine_planner",
        "virtual_leader",
        "obstacle_server",
        "operator",
        "uav1",
        "uav2",
        "uav3",
    }
    for key in (tmp_path / "ks" / "private").iterdir():
        assert stat.S_IMODE(key.stat().st_mode) == 0o600
    assert main(["keys", "create", str(tmp_path / "ks"), "--agents", "3"]) == 2  # never overwrites
    assert "already exists" in capsys.readouterr().err
    assert main(["keys", "create", str(tmp_path / "ks2"), "--agents", "0"]) == 2
    assert main(["keys", "show", str(tmp_path / "nowhere")]) == 2


@pytest.mark.skipif(shutil.which("openssl") is None, reason="needs the openssl command")
def test_sros2_keystore_chains_to_its_ca_verifies_with_openssl_and_grants_exactly_the_node_specs(
    tmp_path: Path,
) -> None:
    assert main(["keys", "create", str(tmp_path / "ks"), "--agents", "3", "--plant", "mavlink", "--sros2"]) == 0
    root = tmp_path / "ks" / "sros2"
    ca_pem = root / "public" / "ca.cert.pem"
    ca = x509.load_pem_x509_certificate(ca_pem.read_bytes())
    members = {m.node: m for m in swarm_members(3, bridges=True)}
    enclaves = sorted(p.parent for p in (root / "enclaves").rglob("cert.pem"))
    assert {"/" + str(e.relative_to(root / "enclaves")) for e in enclaves} == set(members) | set(OBSERVERS)
    for enclave in enclaves:
        cert = x509.load_pem_x509_certificate((enclave / "cert.pem").read_bytes())
        cert.verify_directly_issued_by(ca)  # raises if the chain is broken
        assert stat.S_IMODE((enclave / "key.pem").stat().st_mode) == 0o600
        for doc in ("permissions", "governance"):
            content = enclave / f"{doc}.xml" if doc == "permissions" else root / "enclaves" / "governance.xml"
            signed = tmp_path / "signed.xml"
            cmd = ["openssl", "smime", "-verify", "-text", "-in", str(enclave / f"{doc}.p7s")]
            out = subprocess.run(
                [*cmd, "-CAfile", str(ca_pem), "-out", str(signed)],
                capture_output=True,
                text=True,
            )
            assert out.returncode == 0, (enclave, doc, out.stderr)
            # the signed document is the one next to it (S/MIME text mode: CRLF line ends)
            assert signed.read_bytes().replace(b"\r\n", b"\n") == content.read_bytes(), (enclave, doc)
        node = "/" + str(enclave.relative_to(root / "enclaves"))
        xml = (enclave / "permissions.xml").read_text()
        publish = re.search(r"<publish><topics>(.*?)</topics></publish>", xml).group(1)
        granted = set(re.findall(r"<topic>rt(.*?)</topic>", publish)) - {"/parameter_events", "/rosout"}
        if node in OBSERVERS:  # the monitor, recorder and view publish nothing of the swarm's
            assert granted == set(), node
            continue
        assert granted == set(members[node].publishes), node
        # services: a server reads requests and writes replies, a caller the other way round
        subscribe = re.search(r"<subscribe><topics>(.*?)</topics></subscribe>", xml).group(1)
        m = members[node]
        assert set(re.findall(r"<topic>rq(.*?)Request</topic>", publish)) == set(m.calls), node
        assert set(re.findall(r"<topic>rr(.*?)Reply</topic>", publish)) == set(m.serves), node
        assert set(re.findall(r"<topic>rq(.*?)Request</topic>", subscribe)) == set(m.serves), node
        assert set(re.findall(r"<topic>rr(.*?)Reply</topic>", subscribe)) == set(m.calls), node

    def publishes(node: str) -> str:
        xml = (root / "enclaves" / node.strip("/") / "permissions.xml").read_text()
        return re.search(r"<publish>(.*?)</publish>", xml)[1]

    writers = {node for node in members if "<topic>rq/formation/add_obstacleRequest</topic>" in publishes(node)}
    assert writers == {"/formation_operator"}  # only the operator may call add_obstacle
    # a tampered permissions document no longer verifies
    victim = enclaves[0] / "permissions.p7s"
    victim.write_text(victim.read_text().replace("<default>DENY</default>", "<default>ALLOW</default>"))
    out = subprocess.run(
        ["openssl", "smime", "-verify", "-text", "-in", str(victim), "-CAfile", str(ca_pem), "-out", "/dev/null"],
        capture_output=True,
    )
    assert out.returncode != 0


def test_launch_sros2_stops_at_once_with_the_measured_reason(tmp_path: Path, capsys) -> None:
    from formation_bringup.security import dds_security_available

    if dds_security_available():
        pytest.skip("this Fast DDS has DDS Security")
    scenario = Path(__file__).resolve().parents[3] / "scenarios" / "contrast.yaml"
    code = main(["launch", str(scenario), "--sros2", str(tmp_path), "--out", str(tmp_path / "run")])
    assert code == 2
    err = capsys.readouterr().err
    assert "doesn't have the security libraries" in err and "--sros2" in err
    assert not (tmp_path / "run").exists()
