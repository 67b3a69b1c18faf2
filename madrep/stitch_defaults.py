"""The stitching graph's defaults, written once.

``madrep.data.neighbours.stitch_graph`` takes them as its keyword defaults and the stitch options of
``EmbeddingConfig`` (``madrep.train.configs``) as theirs. The module imports nothing, so that the config
module, and with it ``madrep --help``, stays light.
"""

STITCH_VOXEL = 2.0  # voxel size of the nodes, in steps (per-coordinate RMS displacement of one transition)
STITCH_RADIUS = 0.5  # an observation within this fraction of a move's length of its start also reaches its end
STITCH_COST = "length"  # edge cost: the move's length in steps ("hops": 1 per edge)
STITCH_NODES = "auto"  # voxel up to 8 coordinates, landmarks above
STITCH_MAX_NODES = 4000  # most graph nodes
STITCH_UNIT_NEIGHBOURS = 256  # landmark nodes: nodes a local unit averages over (0: one unit)
STITCH_DIRECTIONAL = False  # landmark nodes: each edge in the fast step along its own direction
GRAPH_MAX_ENTRIES = 1 << 24  # most shortest-path distances kept (BFS from sampled sources beyond)
