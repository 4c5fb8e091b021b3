"""The Modelica-style arm: Pinocchio rigid-body dynamics, robot catalogue, payload, friction, integrator."""
