"""Orchestration of the gait pipeline: offline processing, bag play/record/import, demo, URDF."""
