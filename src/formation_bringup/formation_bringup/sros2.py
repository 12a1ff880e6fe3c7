"""An SROS2 keystore for full ROS 2 installs (DDS Security), written with ``cryptography``.

The layout is the one ``ros2 security create_keystore`` / ``create_enclave`` write (sros2,
Jazzy), so ``ROS_SECURITY_KEYSTORE=DIR`` and ``--ros-args --enclave /uav3/agent`` work with a
Fast DDS built with ``-DSECURITY=ON``::

    DIR/public/{ca.cert.pem, identity_ca.cert.pem, permissions_ca.cert.pem}
    DIR/private/{ca.key.pem, identity_ca.key.pem, permissions_ca.key.pem}   (0600)
    DIR/enclaves/governance.xml, governance.p7s
    DIR/enclaves/<enclave>/{cert.pem, key.pem, governance.p7s, identity_ca.cert.pem,
                            permissions_ca.cert.pem, permissions.xml, permissions.p7s}

One CA (ECDSA P-256, as sros2) signs each enclave's identity certificate and, as S/MIME
(PKCS#7, detached, text), the governance and every permissions document. Each enclave — one
per node of the roster — may publish exactly the topics the roster gives it and subscribe to
the ones it reads (``formation_ros.keys.swarm_members``), plus the ROS graph's own topics; a
service's server reads its requests (``rq/<service>Request``) and writes its replies
(``rr/<service>Reply``), and only the enclaves allowed to call it (the operator) may write its
requests.
"""

from __future__ import annotations

import datetime as dt
import os
import shutil
from collections.abc import Sequence
from pathlib import Path
from xml.sax.saxutils import escape

from cryptography import x509
from cryptography.hazmat.primitives import hashes, serialization
from cryptography.hazmat.primitives.asymmetric import ec
from cryptography.hazmat.primitives.serialization import pkcs7
from cryptography.x509.oid import NameOID
from formation_ros.keys import Member

DOMAIN_ID_ANY = "0-232"
#: topics every ROS 2 node uses (parameter events, rosout) besides its own
ROS_GRAPH_TOPICS = ("/parameter_events", "/rosout")
VALID_DAYS = 3650
#: Enclaves of the processes that only watch the swarm: the launcher's monitor, the recorder and
#: the view (formation_bringup.security.Sros2Run): each may read every topic the roster's nodes
#: publish and publish none but the graph's.
OBSERVERS = ("/formation_monitor", "/formation_recorder", "/formation_view")


def _name(common: str) -> x509.Name:
    return x509.Name([x509.NameAttribute(NameOID.COMMON_NAME, common)])


def _write_private(path: Path, key: ec.EllipticCurvePrivateKey) -> None:
    pem = key.private_bytes(serialization.Encoding.PEM, serialization.PrivateFormat.PKCS8, serialization.NoEncryption())
    fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o600)
    with os.fdopen(fd, "wb") as fh:
        fh.write(pem)


def _cert(
    subject: str, key: ec.EllipticCurvePrivateKey, issuer: x509.Certificate | None, issuer_key, ca: bool
) -> x509.Certificate:
    now = dt.datetime.now(dt.UTC)
    builder = (
        x509.CertificateBuilder()
        .subject_name(_name(subject))
        .issuer_name(issuer.subject if issuer is not None else _name(subject))
        .public_key(key.public_key())
        .serial_number(x509.random_serial_number())
        .not_valid_before(now - dt.timedelta(minutes=5))
        .not_valid_after(now + dt.timedelta(days=VALID_DAYS))
        .add_extension(x509.BasicConstraints(ca=ca, path_length=None), critical=True)
    )
    return builder.sign(issuer_key, hashes.SHA256())


def smime_sign(document: bytes, cert: x509.Certificate, key: ec.EllipticCurvePrivateKey) -> bytes:
    """S/MIME (PKCS#7 detached, text) signature of ``document``, as ``openssl smime -sign -text``."""
    options = [pkcs7.PKCS7Options.DetachedSignature, pkcs7.PKCS7Options.Text]
    return (
        pkcs7.PKCS7SignatureBuilder()
        .set_data(document)
        .add_signer(cert, key, hashes.SHA256())
        .sign(serialization.Encoding.SMIME, options)
    )


def governance_xml() -> str:
    """Every domain: authenticated, encrypted discovery and liveliness, protected topics."""
    return """<?xml version="1.0" encoding="UTF-8"?>
<dds xmlns:xsi="http://www.w3.org/2001/XMLSchema-instance"
     xsi:noNamespaceSchemaLocation="http://www.omg.org/spec/DDS-SECURITY/20170901/omg_shared_ca_governance.xsd">
  <domain_access_rules>
    <domain_rule>
      <domains><id_range><min>0</min><max>232</max></id_range></domains>
      <allow_unauthenticated_participants>false</allow_unauthenticated_participants>
      <enable_join_access_control>true</enable_join_access_control>
      <discovery_protection_kind>ENCRYPT</discovery_protection_kind>
      <liveliness_protection_kind>ENCRYPT</liveliness_protection_kind>
      <rtps_protection_kind>SIGN</rtps_protection_kind>
      <topic_access_rules>
        <topic_rule>
          <topic_expression>*</topic_expression>
          <enable_discovery_protection>true</enable_discovery_protection>
          <enable_liveliness_protection>true</enable_liveliness_protection>
          <enable_read_access_control>true</enable_read_access_control>
          <enable_write_access_control>true</enable_write_access_control>
          <metadata_protection_kind>ENCRYPT</metadata_protection_kind>
          <data_protection_kind>ENCRYPT</data_protection_kind>
        </topic_rule>
      </topic_access_rules>
    </domain_rule>
  </domain_access_rules>
</dds>
"""


def dds_topic(ros_topic: str) -> str:
    """The DDS topic name of a ROS 2 topic (``rt`` prefix, as rmw maps it)."""
    return "rt" + ros_topic


def service_topics(service: str) -> tuple[str, str]:
    """The DDS topics of a ROS 2 service: its requests and its replies (``rq``/``rr``, as rmw maps them)."""
    return f"rq{service}Request", f"rr{service}Reply"


def permissions_xml(
    enclave: str,
    publishes: Sequence[str],
    subscribes: Sequence[str],
    serves: Sequence[str] = (),
    calls: Sequence[str] = (),
) -> str:
    """Grant of one enclave: publish exactly ``publishes``, subscribe ``subscribes`` (+ graph
    topics); a server of ``serves`` reads their requests and writes their replies, a client of
    ``calls`` the other way round."""
    now = dt.datetime.now(dt.UTC)
    start = now.strftime("%Y-%m-%dT%H:%M:%S")
    end = (now + dt.timedelta(days=VALID_DAYS)).strftime("%Y-%m-%dT%H:%M:%S")

    def topics(items: Sequence[str], raw: Sequence[str] = ()) -> str:
        return "".join(f"<topic>{escape(t)}</topic>" for t in [*map(dds_topic, items), *raw])

    pub = [*publishes, *ROS_GRAPH_TOPICS]
    sub = [*subscribes, "/parameter_events"]
    pub_raw = [*(service_topics(s)[1] for s in serves), *(service_topics(s)[0] for s in calls)]
    sub_raw = [*(service_topics(s)[0] for s in serves), *(service_topics(s)[1] for s in calls)]
    return f"""<?xml version="1.0" encoding="UTF-8"?>
<dds xmlns:xsi="http://www.w3.org/2001/XMLSchema-instance"
     xsi:noNamespaceSchemaLocation="http://www.omg.org/spec/DDS-SECURITY/20170901/omg_shared_ca_permissions.xsd">
  <permissions>
    <grant name="{escape(enclave)}">
      <subject_name>CN={escape(enclave)}</subject_name>
      <validity><not_before>{start}</not_before><not_after>{end}</not_after></validity>
      <allow_rule>
        <domains><id_range><min>0</min><max>232</max></id_range></domains>
        <publish><topics>{topics(pub, pub_raw)}</topics></publish>
        <subscribe><topics>{topics(sub, sub_raw)}</topics></subscribe>
      </allow_rule>
      <default>DENY</default>
    </grant>
  </permissions>
</dds>
"""


def write_sros2_keystore(directory: str | os.PathLike, members: Sequence[Member]) -> Path:
    """Write the keystore for ``members`` (one enclave each, named by its ROS node) and the
    :data:`OBSERVERS` into ``directory``."""
    root = Path(directory)
    for sub in ("public", "private", "enclaves"):
        (root / sub).mkdir(parents=True, exist_ok=True)
    os.chmod(root / "private", 0o700)
    ca_key = ec.generate_private_key(ec.SECP256R1())
    ca = _cert("formation_ca", ca_key, None, ca_key, ca=True)
    ca_pem = ca.public_bytes(serialization.Encoding.PEM)
    for name in ("ca", "identity_ca", "permissions_ca"):
        (root / "public" / f"{name}.cert.pem").write_bytes(ca_pem)
        _write_private(root / "private" / f"{name}.key.pem", ca_key)
    governance = governance_xml().encode()
    (root / "enclaves" / "governance.xml").write_bytes(governance)
    governance_p7s = smime_sign(governance, ca, ca_key)
    (root / "enclaves" / "governance.p7s").write_bytes(governance_p7s)
    heard = tuple(dict.fromkeys(t for m in members for t in m.publishes))
    grants = [(m.node, m.publishes, m.subscribes, m.serves, m.calls) for m in members]
    grants += [(observer, (), heard, (), ()) for observer in OBSERVERS]
    for node, publishes, subscribes, serves, calls in grants:
        enclave = root / "enclaves" / node.strip("/")
        enclave.mkdir(parents=True, exist_ok=True)
        key = ec.generate_private_key(ec.SECP256R1())
        cert = _cert(node, key, ca, ca_key, ca=False)
        (enclave / "cert.pem").write_bytes(cert.public_bytes(serialization.Encoding.PEM))
        _write_private(enclave / "key.pem", key)
        for name in ("identity_ca", "permissions_ca"):
            shutil.copyfile(root / "public" / f"{name}.cert.pem", enclave / f"{name}.cert.pem")
        (enclave / "governance.p7s").write_bytes(governance_p7s)
        perms = permissions_xml(node, publishes, subscribes, serves, calls).encode()
        (enclave / "permissions.xml").write_bytes(perms)
        (enclave / "permissions.p7s").write_bytes(smime_sign(perms, ca, ca_key))
    return root
