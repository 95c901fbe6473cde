"""Stage 4, the agents: the baselines of the paper's Table 3 beside CGM (Decision Transformer, and on
its network the ACT-style actor; BC, RvS-R, IQL, CQL) and the one registry of algorithms
(``cgm``, ``cgm-noae``, ``dt``, ``act``, ``bc``, ``rvs``, ``iql``, ``cql``) that training and evaluation read."""
