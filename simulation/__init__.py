"""The world, simulated LiDAR, the mission loop, scenarios, metrics, rendering and the CLI."""
