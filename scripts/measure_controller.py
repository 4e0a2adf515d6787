"""Controller figures quoted in docs/controller.md: tracking residual, solve iterations, posture.

    python scripts/measure_controller.py
"""

import torch

import torchrc
from torchrc.data import LEFT_CENTER, RIGHT_CENTER, TEST_OFFSETS, TRAIN_OFFSETS, training_pattern
from torchrc.robot.control import WholeBodyController


def main():
    torch.set_num_threads(1)
    robot = torchrc.load_robot("asimo")
    ctrl = WholeBodyController(robot)
    P = training_pattern()
    O = torch.stack(list(TRAIN_OFFSETS.values()))
    _, res = ctrl.track(torch.cat([P, P]).expand(4, 512, 2, 3), O, return_residual=True)
    print(f"track residual, 2nd cycle: max {res[:, 256:].max():.2e} mean "
          f"{res[:, 256:].mean():.2e} m")
    its = [ctrl.solve(P[k], O[k % 4], full=True).iterations for k in range(0, 256, 16)]
    print("solve iterations (16 training targets):", min(its), "-", max(its))
    c = torch.tensor([LEFT_CENTER, RIGHT_CENTER], dtype=torch.float64)
    qx = ctrl.solve(c, TEST_OFFSETS["x-test"])
    for n in ("hip_yaw", "hip_pitch", "hip_roll", "hip_z"):
        print(n, round(float(qx[robot.joint_names.index(n)]), 3))


if __name__ == "__main__":
    main()
