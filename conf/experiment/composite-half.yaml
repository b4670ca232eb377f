# @package _global_
# Half the assorted training worlds replaced by compounds of convex parts (concave outlines, stepped
# silhouettes, sloping sides; conf/world/composite.yaml): the same 200 bags of shape randomization, more
# kinds of shape (docs/experiments.md "Compound shapes").
acquire:
  mixed:
    assorted:
      bags: 100
    composite:
      bags: 100
      obstacle_count: [10, 14]
