"""MuJoCo scenes, gaits, metrics, the Gymnasium environment and the hardware bridge."""
