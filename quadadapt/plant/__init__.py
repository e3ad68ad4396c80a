"""The plant: vehicle parameters (paper Table 1), the MjSpec builder of the true vehicle, and ground truth read back from the compiled model. The MJCF itself is package data (quadadapt.models)."""
