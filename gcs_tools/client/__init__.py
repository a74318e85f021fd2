"""Ground-side MAVLink client, one module per protocol, as MAVSDK splits its plugins.

* :mod:`gcs_tools.client.core`: the link to one vehicle (connection, filtered receive,
  resend timing, STATUSTEXT capture), GcsError and the defaults every protocol shares.
* :mod:`gcs_tools.client.mission`: mission upload, download, verify and clear, and the
  MISSION_ITEM_INT encoding of a mission item.
* :mod:`gcs_tools.client.param`: parameter read, set, fetch-all and the integer encodings.
* :mod:`gcs_tools.client.command`: COMMAND_LONG, MAV_CMD_REQUEST_MESSAGE, the vehicles'
  boot clock and the fleet's cooperative start.

Each module says what it reads and writes.  Callers import the protocol they use; this
package re-exports nothing, so each name has one home.
"""
