"""Stage 6, seeing it: off-screen MuJoCo frames and videos, meshcat 3-D scenes as one HTML file, and the
lambda / sigma / sigma2 explorers (sliders over pure functions)."""
