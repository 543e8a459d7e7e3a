"""cdpr-sweep numerics: exact, batched kinematics of N-1 robots with sagging cables.

Imports only numpy, scipy and PyYAML (no torch, no hydra), so the solver runtime stays light.
"""

from .continuation import ContinuationOptions, solve_dk_robust, solve_ik_robust
from .mass_limit import mass_at_pose, workspace_mass_limit
from .newton import NewtonOptions, NewtonResult, NewtonStatus, newton
from .robot import Cable, Robot, load_cable, load_robot
from .solve import solve, solve_dk, solve_ik
from .strategy import SolveResult, Strategy
from .systems import DKSystem, Formulation, IKSystem, MassLimitSystem

__all__ = [
    "Cable", "Robot", "load_cable", "load_robot",
    "IKSystem", "DKSystem", "MassLimitSystem", "Formulation",
    "NewtonOptions", "NewtonResult", "NewtonStatus", "newton",
    "ContinuationOptions", "solve_ik_robust", "solve_dk_robust",
    "mass_at_pose", "workspace_mass_limit",
    "Strategy", "SolveResult", "solve", "solve_ik", "solve_dk",
]
