"""The fused obstacle map: the map (:mod:`~fusion.mapping.obstacle_map`), how it groups cells
into features (:mod:`~fusion.mapping.grouping`), the features' Kalman estimates
(:mod:`~fusion.mapping.features`), its cells (:mod:`~fusion.mapping.cells`), the compiled kernels
(:mod:`~fusion.mapping.kernels`), its settings (:mod:`~fusion.mapping.config`) and policy
(:mod:`~fusion.mapping.policy`); the last two are light, for the planner."""
