"""ROS glue of the formation stack: names, QoS and conversions, kept in one place."""
