"""``formation view`` on bad input: a clear message, exit status 2 for misuse, and a server
that keeps serving; the shipped layout is the generator's output; wss with --tls-cert/--tls-key."""

from __future__ import annotations

import datetime
import shutil
import socket
import ssl
import subprocess
import time

import pytest
from view_support import ROOT, formation, free_port, view_env

pytestmark = pytest.mark.ros


# a hang guard, not a speed check: on a loaded machine the interpreter, rclpy and scipy take 15-30 s to start
def _run(*args: str, timeout: float = 120, offset: int = 2) -> subprocess.CompletedProcess:
    return subprocess.run(
        formation(*args), env=view_env(offset), cwd=ROOT, capture_output=True, text=True, timeout=timeout
    )


def _main(capsys, *args: str) -> tuple[int, str]:
    """``formation ARGS`` in this process (no interpreter start-up): exit status and stderr."""
    from formation_bringup.cli import main

    status = main(list(args))
    return status, capsys.readouterr().err


def test_shipped_layout_is_the_generated_one(tmp_path, capsys):
    out = tmp_path / "layout.json"
    status, err = _main(capsys, "view", "--write-layout", str(out))
    assert status == 0, err
    assert out.read_text() == (ROOT / "docs" / "foxglove" / "formation_layout.json").read_text()
    text = out.read_text()
    for needle in (
        '"panelType": "ThreeDee"',
        '"panelType": "Plot"',
        '"panelType": "Table"',
        "/view/scene",
        "tracking_error",
        "closest_neighbour",
    ):
        assert needle in text


def test_port_in_use_and_missing_bag_are_clear_errors(tmp_path, capsys):
    with socket.socket() as busy:
        busy.bind(("127.0.0.1", 0))
        busy.listen()
        port = busy.getsockname()[1]
        status, err = _main(capsys, "view", "--port", str(port), "--duration", "2")
        launch = _run(
            "launch", str(ROOT / "scenarios" / "contrast.yaml"), "--view", str(port), "--out", str(tmp_path / "run")
        )
    assert status == 2, err
    assert f"--port {port}" in err and "in use" in err and "Traceback" not in err
    # formation launch --view checks the port before any node starts
    assert launch.returncode == 2, launch.stderr
    assert f"--view: port {port} on 127.0.0.1 is not free" in launch.stderr and "Traceback" not in launch.stderr
    assert not (tmp_path / "run").exists()
    status, err = _main(capsys, "view", str(tmp_path / "nope"), "--port", "0")
    assert status == 2 and "no such bag" in err and "Traceback" not in err, err
    status, err = _main(capsys, "view", "--tls-cert", str(tmp_path / "cert.pem"), "--port", "0")
    assert status == 2 and "--tls-cert/--tls-key" in err, err


def test_unknown_domain_is_reported_and_waited_for():
    res = _run("view", "--host", "0.0.0.0", "--port", "0", "--no-topics-warning", "1", "--duration", "3", offset=7)
    assert res.returncode == 0, res.stderr
    assert "warning: --host 0.0.0.0 accepts connections from other machines" in res.stderr
    assert "no formation topics on ROS_DOMAIN_ID=" in res.stderr and "still waiting" in res.stderr
    assert "served 0 messages" in res.stderr  # it waited until told to stop


def _self_signed(tmp_path):
    from cryptography import x509
    from cryptography.hazmat.primitives import hashes, serialization
    from cryptography.hazmat.primitives.asymmetric import ec
    from cryptography.x509.oid import NameOID

    key = ec.generate_private_key(ec.SECP256R1())
    name = x509.Name([x509.NameAttribute(NameOID.COMMON_NAME, "localhost")])
    now = datetime.datetime.now(datetime.UTC)
    cert = (
        x509.CertificateBuilder()
        .subject_name(name)
        .issuer_name(name)
        .public_key(key.public_key())
        .serial_number(1)
        .not_valid_before(now - datetime.timedelta(days=1))
        .not_valid_after(now + datetime.timedelta(days=1))
        .add_extension(x509.SubjectAlternativeName([x509.DNSName("localhost")]), critical=False)
        .sign(key, hashes.SHA256())
    )
    cert_path, key_path = tmp_path / "cert.pem", tmp_path / "key.pem"
    cert_path.write_bytes(cert.public_bytes(serialization.Encoding.PEM))
    key_path.write_bytes(
        key.private_bytes(serialization.Encoding.PEM, serialization.PrivateFormat.PKCS8, serialization.NoEncryption())
    )
    return cert_path, key_path


def test_damaged_bag_is_salvaged_and_served_over_wss(viewed_flight, tmp_path):
    """A bag cut mid-file (a killed recorder) is served from what is whole, with the salvage warning."""
    from websockets.sync.client import connect

    damaged = tmp_path / "damaged"
    damaged.mkdir()
    (mcap,) = viewed_flight.bag.glob("*.mcap")
    data = mcap.read_bytes()
    (damaged / mcap.name).write_bytes(data[: int(len(data) * 0.6)])
    cert, key = _self_signed(tmp_path)
    port = free_port()
    proc = subprocess.Popen(
        formation("view", str(damaged), "--port", str(port), "--tls-cert", str(cert), "--tls-key", str(key)),
        env=view_env(3),
        cwd=ROOT,
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
    )
    try:
        context = ssl.create_default_context(cafile=str(cert))
        deadline = time.monotonic() + 30
        while True:
            try:
                ws = connect(f"wss://localhost:{port}", subprotocols=["foxglove.sdk.v1"], ssl=context, open_timeout=5)
                break
            except OSError:
                assert time.monotonic() < deadline and proc.poll() is None, "no wss server"
                time.sleep(0.1)
        with ws:
            info = ws.recv(timeout=10)
            assert '"serverInfo"' in info and "playbackControl" in info
    finally:
        proc.terminate()
        out, _ = proc.communicate(timeout=15)
    assert "not a complete bag" in out and "formation record --repair" in out, out
    assert "wss://" in out, out
    shutil.rmtree(damaged)
