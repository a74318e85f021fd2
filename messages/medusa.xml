<?xml version="1.0"?>
<!--
  MEDUSA fleet MAVLink dialect: the single definition of what the MEDUSA stack puts on a
  MAVLink wire beyond common.xml.

  Ids policy (see README.md): custom messages use ids 53000-53099 and the dialect's MAV_CMD
  extension uses 53000-53099; neither range is used by common.xml, ardupilotmega.xml or any
  dialect pymavlink ships. Units are the strings of pymavlink's mavschema.xsd (SI_Unit);
  a field with no fitting unit string has no units= and says "dimensionless" (or names its
  unit) in its description.

  common.xml is not vendored: messages/generate.py stages this file next to the copy that the
  installed pymavlink ships (pymavlink/dialects/v20/common.xml and its includes).
-->
<mavlink>
  <include>common.xml</include>
  <enums>
    <enum name="MEDUSA_COMMS_MODE">
      <description>How a vehicle decides when to broadcast its coordination state (MEDUSA_COORD_STATE) to its neighbours over the acoustic network.</description>
      <entry value="0" name="MEDUSA_COMMS_MODE_CONTINUOUS">
        <description>Send at every control step (ideal network; a baseline for comparison).</description>
      </entry>
      <entry value="1" name="MEDUSA_COMMS_MODE_PERIODIC">
        <description>Send at a fixed rate (the rate is given with the mode, e.g. param4 of MAV_CMD_MEDUSA_COOP_START).</description>
      </entry>
      <entry value="2" name="MEDUSA_COMMS_MODE_TIME_TRIGGERED">
        <description>Event-triggered: send when the local estimation error reaches a time-dependent threshold c0 + c1 exp(-alpha t).</description>
      </entry>
      <entry value="3" name="MEDUSA_COMMS_MODE_STATE_TRIGGERED">
        <description>Event-triggered: send when the local estimation error reaches a threshold that depends on the estimated disagreement with the neighbours.</description>
      </entry>
    </enum>
    <enum name="MEDUSA_ALIGN_STATE">
      <description>Phase of the optical beam alignment of a vehicle's optical modem head (paper section 4).</description>
      <entry value="0" name="MEDUSA_ALIGN_STATE_IDLE">
        <description>No optical partner is scheduled: the head is parked.</description>
      </entry>
      <entry value="1" name="MEDUSA_ALIGN_STATE_ROUGH">
        <description>Rough alignment (eqs. 16-20): the head points at the partner's position estimated from its path and its estimated gamma.</description>
      </entry>
      <entry value="2" name="MEDUSA_ALIGN_STATE_SWEEPING">
        <description>Refined alignment (eq. 21): a sinusoidal sweep around the rough angle, searching for received power above the lock threshold.</description>
      </entry>
      <entry value="3" name="MEDUSA_ALIGN_STATE_LOCKED">
        <description>Locked: the offset that gave power above the threshold is held on top of the rough angle.</description>
      </entry>
    </enum>
    <enum name="MAV_CMD">
      <!-- 53000-53099: MEDUSA commands (collide with nothing in common.xml or ardupilotmega.xml) -->
      <entry value="53000" name="MAV_CMD_MEDUSA_COOP_START" hasLocation="false" isDestination="false">
        <description>Start the cooperative path-following mission of the whole fleet at a common start time. Send to each vehicle (or broadcast with target_system 0); each vehicle acknowledges with COMMAND_ACK.</description>
        <param index="1" label="Start Time" units="s" minValue="0">Start time on the shared boot clock (in SITL the shared simulated clock), in seconds. 0: start now.</param>
        <param index="2" label="Formation Speed" minValue="0">Formation normalised speed u_L, the desired rate of gamma, in 1/s (mavschema.xsd has no 1/s unit string; Hz would read as a sending rate). 0: derive from the mission speed and path length.</param>
        <param index="3" label="Comms Mode" enum="MEDUSA_COMMS_MODE">How each vehicle decides when to broadcast its coordination state.</param>
        <param index="4" label="Periodic Rate" units="Hz" minValue="0">Broadcast rate for MEDUSA_COMMS_MODE_PERIODIC. Ignored in the other modes.</param>
        <param index="5" reserved="true" default="0"/>
        <param index="6" reserved="true" default="0"/>
        <param index="7" reserved="true" default="0"/>
      </entry>
    </enum>
  </enums>
  <messages>
    <message id="53000" name="MEDUSA_COORD_STATE">
      <description>Coordination state of one vehicle for cooperative path following, broadcast to its neighbours over the low-rate acoustic modem. The sending vehicle is the MAVLink system id in the header. Kept to 8 bytes of payload so that the whole unsigned MAVLink 2 frame is at most 21 bytes.</description>
      <field type="uint32_t" name="time_boot_ms" units="ms">Time at which gamma was sampled, on the sender's boot clock (in SITL the shared simulated clock).</field>
      <field type="float" name="gamma">Normalised path progress gamma = s/L (arc length over path length), dimensionless (mavschema.xsd has no unit string for a pure number).</field>
    </message>
    <message id="53001" name="MEDUSA_MODEM_STATUS">
      <description>State of the vehicle's acoustic modem (its transmit queue and what it sent, dropped, received and refused), for the ground station. Sent on the ground link, not on the acoustic link.</description>
      <field type="uint32_t" name="time_boot_ms" units="ms">Timestamp (time since system boot; in SITL the shared simulated clock).</field>
      <field type="uint32_t" name="tx_sent">Frames the modem has transmitted since boot (a count, dimensionless).</field>
      <field type="uint32_t" name="tx_dropped">Frames the modem refused or dropped (queue full, too long) since boot (a count, dimensionless).</field>
      <field type="uint32_t" name="rx_frames">Coordination frames received and accepted since boot (a count, dimensionless).</field>
      <field type="uint32_t" name="rx_rejected">Received frames dropped by the vehicle (bad CRC, foreign dialect, wrong length, own echo) since boot (a count, dimensionless).</field>
      <field type="uint16_t" name="tx_queue_len">Frames waiting in the modem's transmit queue (a count, dimensionless).</field>
    </message>
    <message id="53002" name="MEDUSA_OPTICAL_STATUS">
      <description>State of the vehicle's optical modem and its beam alignment towards its current optical partner, for the ground station. Sent on the ground link, not on the optical link.</description>
      <field type="uint32_t" name="time_boot_ms" units="ms">Timestamp (time since system boot; in SITL the shared simulated clock).</field>
      <field type="float" name="pan_angle" units="rad">Pan axis angle of the optical head relative to the hull's bow, as reported by the pan actuator (positive to starboard).</field>
      <field type="float" name="rx_power" units="dBm">Optical power the photodiode front end receives (NaN before the first report).</field>
      <field type="uint32_t" name="bytes_rx" units="bytes">Bulk-data bytes received and verified over the optical link since boot.</field>
      <field type="uint32_t" name="bytes_tx" units="bytes">Bulk-data bytes served to optical partners since boot.</field>
      <field type="uint8_t" name="partner">System id of the current optical partner (an id, dimensionless); 0 when none is scheduled.</field>
      <field type="uint8_t" name="align_state" enum="MEDUSA_ALIGN_STATE">Phase of the beam alignment (an enum, dimensionless).</field>
      <field type="uint8_t" name="link_up">1 when frames from the partner decode over the optical link, else 0 (a flag, dimensionless).</field>
    </message>
  </messages>
</mavlink>
