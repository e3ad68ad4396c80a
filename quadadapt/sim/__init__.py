"""Flying: one control-update pipeline for N >= 1 flights (loop.py), the single flight in mjcb_control (flight.py), batches on mujoco.batch (batch.py), the recorder and the divergence monitor."""
