"""``formation view``: a Foxglove WebSocket view of a live swarm or of a recorded bag.

* :mod:`.channels` -- the channels the view serves (names, schemas) and :class:`.channels.ViewServer`,
  the Foxglove WebSocket server that owns them;
* :mod:`.model` -- the swarm as the view knows it, fed with the raw CDR bytes of the formation
  topics (live or from a bag), one frame per control step;
* :mod:`.scene` -- a frame as ``foxglove.SceneUpdate`` and ``foxglove.FrameTransforms``;
* :mod:`.metrics` -- a frame's per-agent metrics and the swarm's accuracy so far (JSON channel);
* :mod:`.ros_source` -- the live source: an rclpy node subscribing raw to every formation topic;
* :mod:`.bag_source` -- the offline source: a bag played with Foxglove's playback controls;
* :mod:`.layout` -- the shipped Foxglove layout (``docs/foxglove/formation_layout.json``).

Nothing in the swarm imports this package; the view only subscribes.
"""

#: the Foxglove WebSocket port (Foxglove's default); here so that the CLI needs no SDK import
DEFAULT_PORT = 8765
