# A message a node refused before any of its logic saw it (formation_ros.auth), published on
# /formation/alarms by the receiving node; `formation analyze` lists them from a bag.

uint8 REASON_UNSIGNED=0      # no signature
uint8 REASON_UNKNOWN_SENDER=1  # sender not in the roster
uint8 REASON_BAD_SIGNATURE=2 # signature does not verify under the sender's public key
uint8 REASON_ROLE=3          # a valid sender publishing what its role does not allow (a topic or an agent id not its own)
uint8 REASON_REPLAY=4        # sequence not above the last one accepted from that sender on that topic
uint8 REASON_STALE=5         # signed longer ago than the receiver's age window
uint8 REASON_FUTURE=6        # signed in the receiver's future
uint8 REASON_IMPLAUSIBLE=7   # validly signed, but the content contradicts the flight limits or the scenario

std_msgs/Header header       # stamp: the receiver's system clock when it dropped the message
string receiver              # fully qualified name of the node that dropped it
string topic                 # topic the message came on
string sender                # the sender the message claims (Auth.sender; empty if unsigned)
string publisher_gid         # the topic's publishers the roster does not list for it: 'node gid=<hex>; ...' (rclpy's
                             # message info carries no publisher GID on this build, so the graph names the candidates)
uint8 reason                 # REASON_*
string detail                # human-readable reason
uint64 count                 # messages dropped so far by this receiver for this topic, sender and reason
