# Who signed a message, and the signature that proves it (docs/reliability.md, "Threat model").
# Carried as the last field `auth` of every message the swarm acts on. The signature is Ed25519
# (RFC 8032) by the sender's private key over the CDR serialisation of the whole message with
# `signature` empty (sender, sequence and stamp_ns are signed too). formation_ros.auth signs on
# publish and verifies before any callback sees the message; the public keys, each node's role
# and the topics it may publish are in the run's roster (formation keys create).

string sender                # roster name of the signing node: uav<i>, affine_planner, virtual_leader, obstacle_server, bridge<i>
uint64 sequence              # per-sender counter, +1 for every message it signs (replay: a receiver keeps the highest per topic)
int64 stamp_ns               # sender's system clock when it signed [ns since the Unix epoch] (receivers drop stamps too old or in the future)
uint8[] signature            # 64-byte Ed25519 signature; empty = unsigned (formation launch --insecure)
