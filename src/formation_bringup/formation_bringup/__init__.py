"""The ``formation`` command and the tools that sit on top of the nodes (no node imports this)."""
