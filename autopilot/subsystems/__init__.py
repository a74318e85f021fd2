"""The autopilot's subsystems, each owning its state behind a narrow interface.

`base` holds what they share (the `Subsystem` protocol, command results, the event outbox);
`autopilot.vehicle` puts them together and is the only way in from outside.
"""
