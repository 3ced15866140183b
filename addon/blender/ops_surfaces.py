"""Operator "Make compatible pair": two parametric surfaces on matching grids (19.1).

Placeholder so that the add-on registers while the operator is being written.
"""

classes = ()
