"""The vehicle's MAVLink services as pure state machines: messages in, messages out, sim time."""
