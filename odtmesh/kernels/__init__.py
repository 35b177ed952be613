"""The compiled kernels and the numpy geometry under everything else: incidence and
colouring (``topology``), simplex geometry and Lemma 1 (``simplex``), angles and shapes,
whole-mesh statistics, the feasibility of a move, interpolation errors and quadrature
rules, and the machinery that compiles them (``compiled``, ahead of time or on first use).
Nothing here imports another odtmesh family."""
