"""Stage 2, the advantage module (paper Eq. 2-7): expectile regression, the value function V(s), GAE
relabelling to D^AE, and the advantage predictor c(s)."""
