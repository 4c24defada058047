"""The object optimizer: per generated frame, the hand-held object's 6-DoF pose and the holding
hands' fingers, fitted to the synthesised hands (IMoS, Ghosh et al. 2023), in milliseconds.

    opt = ObjectOptimizer(body, landmarks, object_vertices, object_faces)
    state = opt.start(rest, grasp_world, grasp_fingers, object_pose, holding)
    for each generated frame: result = opt.step(state, world, contact_prob)

`energy` holds the energy and the hands' kinematics, `solver` the optimizer (`ObjectOptimizer`),
`solve` its per-frame Gauss-Newton solve, `state` the data it carries from frame to frame, `lie`
the rotation helpers, `handover` the offhand switch, `quality` the measures shared with evaluation
(contact distance, penetration depth, jitter). The comparison with the authors'
`scipy.optimize.least_squares` formulation is benchmarks/optimizer.py.
"""

from service.optimizer import quality
from service.optimizer.solver import FrameResult, ObjectOptimizer, OptimizerState, Weights

__all__ = ["FrameResult", "ObjectOptimizer", "OptimizerState", "Weights", "quality"]
