"""Cross-package tests: the session's isolation (own ROS domain, loopback UDP, no shared memory)
and the clean-up check live in the repository's conftest.py, shared with every package's test/
folder. This file only puts tests/ on sys.path (launch_support, the bag helpers)."""
