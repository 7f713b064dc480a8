"""Superquadric body, 12-DOF walking kinematics, normative motion curves, silhouette rendering and fitting."""
