"""rosbag2 bags of the formation stack: message definitions, reading, salvage, repair, analysis.

One import for the three modules that do the work (the public names of each are re-exported
here): :mod:`formation_bringup.bag_types` (definitions, type hashes, QoS),
:mod:`formation_bringup.bag_storage` (reading, salvage, repair) and
:mod:`formation_bringup.bag_flight` (a flight read back).

Shared by ``formation record`` (definitions, repair), ``formation analyze`` / ``plot`` /
``animate`` (reading a flight back) and ``formation play`` (raw messages with their QoS).

* :func:`message_definition` builds the complete ``ros2msg`` definition of a type the way
  rosbag2 does (``rosbag2_cpp::LocalMessageDefinitionSource``): the type's own ``.msg`` text from
  its package's installed share directory, then every dependency, depth first, each after a
  line of 80 ``=`` and ``MSG: <type as written>``; plus its RIHS01 type hash (from the
  ``.json`` rosidl installs next to the ``.msg``, else computed by ``rosbags``).
* :func:`open_bag` reads a bag directory (or a bare ``.mcap`` / ``.db3`` file) through
  ``rosbags``. A bag whose recorder was killed has no ``metadata.yaml`` (and, for MCAP, no
  summary or footer): it is *salvaged* instead -- the MCAP records are scanned up to the last
  complete one, the SQLite database is read from a copy (which rolls a hot journal back) --
  without touching the bag. :func:`repair_bag` rewrites such a bag in place into a complete
  one (``formation record --repair``), keeping the damaged file as ``<file>.damaged``.
* :func:`flight_log_from_bag` feeds a :class:`formation_ros.flight_log.FlightLog` from a bag:
  the planner's latched ``/formation/nominal`` carries nominal, graph, stress, agent radius and
  tolerance, so the bag alone is enough; :func:`load_flight` returns the FlightRecord of a bag
  or of a run directory (``trajectory.npz``).

Message payloads stay the raw CDR bytes the publishers sent; decoding uses the generated rclpy
classes (``rclpy.serialization.deserialize_message``), so a bag decodes exactly as the topic did.
"""

from formation_bringup.bag_flight import BagFlight, flight_log_from_bag, load_flight
from formation_bringup.bag_storage import Bag, BagTopic, RepairReport, is_bag, needs_repair, open_bag, repair_bag
from formation_bringup.bag_types import (
    DELIMITER,
    EXTRA_DEFAULT_TYPES,
    MCAP_MAGIC,
    RECORDING_MARKER,
    STORAGE_SUFFIX,
    BagError,
    adapted_qos,
    is_default_type,
    message_class,
    message_definition,
    qos_to_rosbags,
    typestore_from_definition,
)

__all__ = [
    "DELIMITER",
    "EXTRA_DEFAULT_TYPES",
    "MCAP_MAGIC",
    "RECORDING_MARKER",
    "STORAGE_SUFFIX",
    "Bag",
    "BagError",
    "BagFlight",
    "BagTopic",
    "RepairReport",
    "adapted_qos",
    "flight_log_from_bag",
    "is_bag",
    "is_default_type",
    "load_flight",
    "message_class",
    "message_definition",
    "needs_repair",
    "open_bag",
    "qos_to_rosbags",
    "repair_bag",
    "typestore_from_definition",
]
