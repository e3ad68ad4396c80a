"""Online inertia estimators behind one interface (base.py): the paper's law (paper.py) and the estimators beside it. One runs in the control role, any number in shadow."""
