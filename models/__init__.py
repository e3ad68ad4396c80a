"""Package data: the quadrotor MJCF (see quadrotor/README.md)."""
