"""What the companion and the simulator legitimately share: the contracts of the wires between them.

Typed messages with units and frames in their names, errors and the one-line CLI error handling,
the Hall wire format, PX4's mode and type_mask tables, gravity and the arm geometry, quaternion
maths as plain functions. Imports only numpy, pymavlink's enums and the standard library (the
Odroid install has no numba). Frame conversions (NWU/FLU <-> NED/FRD) and the Hall volts <-> length
model are deliberately NOT here: each side has its own, pinned by its own known-vector tests, so a
wrong sign or calibration on one side fails a closed-loop test instead of cancelling out
(docs/architecture.md).
"""
