"""Goal babbling: learning the inverse kinematics from the robot's own movements, no controller.

::

    from torchrc.babbling import GoalBabbling
    m = GoalBabbling(learner="reservoir", seed=0)   # or learner="mlp"
    m.prepare(total=100_000)
    for _ in range(200):
        m.babble()                                   # 500 executed postures each
    m.training_error()                               # eq. (6) on the training pattern, per offset
    m.predict(targets, offsets)                      # the model protocol

or under Lightning: ``torchrc fit --config babbling``. See ``docs/babbling.md``.
"""

from torchrc.babbling.data import BabblingTicks
from torchrc.babbling.goals import GoalChunk, GoalStream
from torchrc.babbling.home import HOME_POSTURE, home_vector
from torchrc.babbling.mlp_learner import MLPLearner
from torchrc.babbling.module import LEARNERS, GoalBabbling
from torchrc.babbling.reservoir_learner import ReservoirLearner
from torchrc.babbling.weights import efficiency_weights

__all__ = ["BabblingTicks", "GoalBabbling", "GoalChunk", "GoalStream", "HOME_POSTURE", "LEARNERS",
           "MLPLearner", "ReservoirLearner", "efficiency_weights", "home_vector"]
