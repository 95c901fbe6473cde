"""Stage 4, the agents: the baselines beside CGM (Decision Transformer, BC) and the one registry of
algorithms (``cgm``, ``cgm-noae``, ``dt``, ``bc``) that training and evaluation read."""
