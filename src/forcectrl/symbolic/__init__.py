"""CasADi building blocks that work on numbers and on symbols alike, shared by the generator
(``modelgen`` emits them into the generated functions) and the closed loop.

- :mod:`~forcectrl.symbolic.linalg`: LDL^T factorisation and SPD solves without pivoting;
- :mod:`~forcectrl.symbolic.orientation`: rpy matrices, the quaternion and approach-axis
  errors of the orientation task;
- :mod:`~forcectrl.symbolic.layout`: the controller's parameter and state layout.

Imports: CasADi and numpy only; nothing else of forcectrl.
"""
