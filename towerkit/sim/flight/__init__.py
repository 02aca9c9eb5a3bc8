"""Flight: what the aircraft does and what it is. Approach trajectories (`simulate_approach`), speed and height
profiles, attitude, aircraft types and their meshes, and the scenario table of a dataset. Imports nothing of
`observation` or `rendering` (tests/test_layering.py)."""
